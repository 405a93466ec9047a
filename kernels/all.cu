/* The one translation unit build.rs hands to nvcc: every kernel file, so that the
 * crate embeds a single fatbin (src/cuda/mod.rs; src/cuda/engine.rs loads it). */
#include "fluid.cu"
#include "fluid3.cu"
#include "psc.cu"
#include "psc3.cu"
#include "dem.cu"
#include "dem3.cu"
#include "drag.cu"
