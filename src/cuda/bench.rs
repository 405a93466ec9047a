//! `psc-lbm bench --backend cuda`: device-to-device copy bandwidth, then MLUPS of
//! `stream_collide` (f32, BGK, inlet/outlet + walls channel) on 4000 x 1000 and on
//! a lattice that fills most of the card, as effective bandwidth
//! (72 B/cell/step in f32: 9 reads + 9 writes of 4 B) and as a fraction of the
//! measured copy bandwidth. Timed with CUDA events after a warm-up, median of
//! repeats. Then the particle cases (bench_particles). Prints; asserts nothing.
use super::engine::{Ctx, CudaEngine};
use super::{Real, GIB};
use crate::bench::channel_params;
use anyhow::Result;
use cudarc::driver::sys::CUevent_flags;
use cudarc::driver::{CudaContext, CudaStream};
use std::sync::Arc;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times `f` on `stream` with events, in milliseconds.
pub fn time_ms(stream: &Arc<CudaStream>, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let a = stream
        .record_event(Some(CUevent_flags::CU_EVENT_DEFAULT))
        .cx("event")?;
    f()?;
    let b = stream
        .record_event(Some(CUevent_flags::CU_EVENT_DEFAULT))
        .cx("event")?;
    Ok(a.elapsed_ms(&b).cx("event")? as f64)
}

/// Device-to-device copy bandwidth in GB/s (bytes read + written), median of `reps`.
pub fn copy_bandwidth(ctx: &Arc<CudaContext>, reps: usize) -> Result<(f64, usize)> {
    let stream = ctx.default_stream();
    let (free, _) = ctx.mem_get_info().cx("memory")?;
    let bytes = (4usize << 30).min(free / 4) & !0xffff;
    let src = stream.alloc_zeros::<u8>(bytes).cx("copy buffer")?;
    let mut dst = stream.alloc_zeros::<u8>(bytes).cx("copy buffer")?;
    for _ in 0..2 {
        stream.memcpy_dtod(&src, &mut dst).cx("copy")?;
    }
    let mut v = Vec::new();
    for _ in 0..reps {
        let ms = time_ms(&stream, || stream.memcpy_dtod(&src, &mut dst).cx("copy"))?;
        v.push(2.0 * bytes as f64 / (ms * 1e-3) / 1e9);
    }
    Ok((median(v), bytes))
}

/// Median MLUPS of `reps` blocks of `steps` fluid steps (stream_collide + swap).
pub fn fluid_mlups<T: Real>(e: &mut CudaEngine<T>, steps: u64, reps: usize) -> Result<f64> {
    step_mlups(e, steps, reps, |e| e.launch_stream_collide(false))
}

/// Median MLUPS of `reps` blocks of `steps` steps of the 3D lattice
/// (stream_collide3 + swap).
pub fn fluid3_mlups<T: Real>(e: &mut CudaEngine<T>, steps: u64, reps: usize) -> Result<f64> {
    step_mlups(e, steps, reps, |e| e.launch_stream_collide3(false))
}

/// Median MLUPS of `reps` blocks of `steps` launches of `step` (each followed by
/// the swap), after a warm-up of ten.
fn step_mlups<T: Real>(
    e: &mut CudaEngine<T>,
    steps: u64,
    reps: usize,
    step: impl Fn(&mut CudaEngine<T>) -> Result<()>,
) -> Result<f64> {
    for _ in 0..10 {
        step(e)?;
        e.swap();
    }
    e.synchronize()?;
    let stream = e.stream().clone();
    let mut v = Vec::new();
    for _ in 0..reps {
        let ms = time_ms(&stream, || {
            for _ in 0..steps {
                step(e)?;
                e.swap();
            }
            Ok(())
        })?;
        v.push(e.n as f64 * steps as f64 / (ms * 1e-3) / 1e6);
    }
    e.synchronize()?;
    Ok(median(v))
}

/// A 3D duct (walls in y and z, x periodic, a body force) of `n` cells a side
/// at rest, filled on the host.
pub(super) fn duct3(n: usize) -> crate::engine::EngineInit {
    let p = duct3_params(n);
    let cells = n * n * n;
    let f = (0..crate::lattice3::Q3 * cells)
        .map(|k| crate::lattice3::W3[k / cells])
        .collect();
    crate::engine::EngineInit {
        spheres: None,
        params: p,
        f,
        particles: None,
    }
}

/// The parameters of [`duct3`].
fn duct3_params(n: usize) -> crate::params::LbmParams {
    crate::params::LbmParams {
        nx: n as i32,
        ny: n as i32,
        nz: n as i32,
        boundary_x: crate::params::BOUNDARY_X_PERIODIC,
        boundary_y: crate::params::BOUNDARY_Y_WALLS,
        boundary_z: crate::params::BOUNDARY_Z_WALLS,
        omega_plus: 1.0 / 0.8,
        omega_minus: 1.0 / 0.8,
        tau: 0.8,
        force_x: 1e-6,
        rho_outlet: 1.0,
        ..Default::default()
    }
}

/// Median MLUPS of `reps` blocks of `steps` fluid steps replayed from one CUDA
/// graph of `per_graph` steps (an even number: the graph ends on the buffers it
/// started from). Launch gaps between the kernels of a graph are smaller than
/// between separately launched kernels.
pub fn fluid_mlups_graph<T: Real>(
    e: &mut CudaEngine<T>,
    steps: u64,
    per_graph: u64,
    reps: usize,
) -> Result<f64> {
    use cudarc::driver::sys::{CUgraphInstantiate_flags, CUstreamCaptureMode};
    assert!(per_graph % 2 == 0 && per_graph > 0);
    e.synchronize()?;
    let stream = e.stream().clone();
    stream
        .begin_capture(CUstreamCaptureMode::CU_STREAM_CAPTURE_MODE_THREAD_LOCAL)
        .cx("graph capture")?;
    for _ in 0..per_graph {
        e.launch_stream_collide(false)?;
        e.swap();
    }
    let graph = stream
        .end_capture(CUgraphInstantiate_flags(0))
        .cx("graph capture")?
        .ok_or_else(|| anyhow::anyhow!("empty graph"))?;
    graph.upload().cx("graph upload")?;
    let launches = steps.div_ceil(per_graph);
    for _ in 0..2 {
        graph.launch().cx("graph launch")?;
    }
    let mut v = Vec::new();
    for _ in 0..reps {
        let ms = time_ms(&stream, || {
            for _ in 0..launches {
                graph.launch().cx("graph launch")?;
            }
            Ok(())
        })?;
        v.push(e.n as f64 * (launches * per_graph) as f64 / (ms * 1e-3) / 1e6);
    }
    e.synchronize()?;
    Ok(median(v))
}

/// The large lattice: the biggest of a few that fits in 80 % of the free memory.
fn big_lattice<T: Real>(free: usize) -> Option<(usize, usize)> {
    [
        (32768, 16384),
        (16384, 16384),
        (16384, 8192),
        (8192, 4096),
        (4096, 2048),
    ]
    .into_iter()
    .find(|&(nx, ny)| (CudaEngine::<T>::bytes_needed(nx, ny, 1, None) as f64) < 0.8 * free as f64)
}

pub fn run(steps: u64, ordinal: usize, only: Option<crate::bench::Part>) -> Result<()> {
    use crate::bench::Part;
    let ctx = super::context(ordinal)?;
    let dev = super::devices()?
        .into_iter()
        .nth(ordinal)
        .unwrap_or_default();
    println!("device {ordinal}: {dev}");
    println!("kernels: {}", super::KERNEL_TARGETS);
    let (bw, bytes) = copy_bandwidth(&ctx, 9)?;
    println!(
        "copy bandwidth (cuMemcpyDtoD of {:.1} GiB, read + write, median of 9): {bw:.0} GB/s",
        bytes as f64 / GIB
    );
    let (free, _) = ctx.mem_get_info().cx("memory")?;
    drop(ctx);
    let reps = 7;
    let mut rows = Vec::new();
    let mut lattices = vec![(4000usize, 1000usize)];
    if only.is_none_or(|p| p == Part::Fluid) {
        fluid_part(steps, ordinal, bw, free, reps, &mut rows, &mut lattices)?;
    }
    if only.is_none_or(|p| p == Part::Spheres) {
        super::bench_particles::spheres3(steps, ordinal)?;
    }
    if only.is_none_or(|p| p == Part::Disks) {
        super::bench_particles::run(steps, ordinal)?;
    }
    if only.is_some_and(|p| p != Part::Fluid) {
        return Ok(());
    }
    println!("summary (f32 fluid-only, best block):");
    for &(nx, ny) in &lattices {
        let best = rows
            .iter()
            .filter(|r| r.0 == nx && r.1 == ny)
            .max_by(|a, b| a.3.total_cmp(&b.3))
            .expect("rows");
        println!(
            "  {nx}x{ny}: {:.0} MLUPS, {:.0} GB/s = {:.1} % of the {bw:.0} GB/s copy bandwidth (block {}{})",
            best.3,
            best.4,
            100.0 * best.4 / bw,
            best.2,
            if best.5 { ", streaming stores" } else { "" }
        );
    }
    Ok(())
}

/// Rows of the fluid-only lattices: (nx, ny, block, MLUPS, GB/s, streaming stores).
type FluidRows = Vec<(usize, usize, u32, f64, f64, bool)>;

/// The fluid-only part of [`run`]: the 2D lattices (blocks, streaming stores,
/// graphs), f64, and the 3D ducts; `bw` the copy bandwidth, `free` the
/// card's free memory.
fn fluid_part(
    steps: u64,
    ordinal: usize,
    bw: f64,
    free: usize,
    reps: usize,
    rows: &mut FluidRows,
    lattices: &mut Vec<(usize, usize)>,
) -> Result<()> {
    for b in [(16384, 16384), (32768, 16384)] {
        if (CudaEngine::<f32>::bytes_needed(b.0, b.1, 1, None) as f64) < 0.8 * free as f64 {
            lattices.push(b);
        }
    }
    if lattices.len() == 1 {
        if let Some(b) = big_lattice::<f32>(free) {
            lattices.push(b);
        }
    }
    for &(nx, ny) in lattices.iter() {
        let mut e = CudaEngine::<f32>::new_filled(channel_params(nx, ny), ordinal)?;
        let big_steps = if nx * ny > 100_000_000 {
            (steps / 3).max(5)
        } else {
            steps
        };
        for streaming in [false, true] {
            e.set_streaming(streaming);
            for block in [64, 128, 256] {
                e.set_block(block);
                let m = fluid_mlups(&mut e, big_steps, reps)?;
                let gbs = m * 72.0 / 1e3;
                let kind = if streaming { "cs" } else { "  " };
                println!(
                    "stream_collide f32 BGK {nx}x{ny} block {block:>3} {kind}: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
                    100.0 * gbs / bw
                );
                rows.push((nx, ny, block, m, gbs, streaming));
            }
        }
    }
    {
        // the paper lattice: launch gaps (graphs of 20 steps) and the tail of the
        // grid (fewer block rows, each looping over rows)
        let (nx, ny) = (4000usize, 1000usize);
        let (block, streaming) = rows
            .iter()
            .filter(|r| r.0 == nx && r.1 == ny)
            .max_by(|a, b| a.3.total_cmp(&b.3))
            .map(|r| (r.2, r.5))
            .expect("rows");
        let mut e = CudaEngine::<f32>::new_filled(channel_params(nx, ny), ordinal)?;
        e.set_block(block);
        e.set_streaming(streaming);
        for grid_rows in [0u32, 500, 250, 125] {
            e.set_grid_rows(grid_rows);
            let plain = fluid_mlups(&mut e, steps, reps)?;
            let graph = fluid_mlups_graph(&mut e, steps, 20, reps)?;
            let rows_label = if grid_rows == 0 { ny as u32 } else { grid_rows };
            let mut kinds = vec![("launches", plain), ("graph of 20", graph)];
            if grid_rows == 0 {
                // each step scheduled while the one before drains (sm_90 on)
                e.set_programmatic(true);
                // (a card or driver that refuses it ends these two rows only)
                match fluid_mlups(&mut e, steps, reps)
                    .and_then(|a| Ok((a, fluid_mlups_graph(&mut e, steps, 20, reps)?)))
                {
                    Ok((a, b)) => kinds.extend([("pdl", a), ("pdl graph", b)]),
                    Err(err) => println!("stream_collide with pdl: not run: {err:#}"),
                }
                e.set_programmatic(false);
            }
            for (kind, m) in kinds {
                let gbs = m * 72.0 / 1e3;
                println!(
                    "stream_collide f32 BGK {nx}x{ny} block {block:>3} {rows_label:>4} block rows, {kind:<11}: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
                    100.0 * gbs / bw
                );
            }
        }
    }
    {
        let (nx, ny) = (4000, 1000);
        let mut e = CudaEngine::<f64>::new_filled(channel_params(nx, ny), ordinal)?;
        let m = fluid_mlups(&mut e, steps, reps)?;
        let gbs = m * 144.0 / 1e3;
        println!(
            "stream_collide f64 BGK {nx}x{ny} block {:>3}: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
            e.block,
            100.0 * gbs / bw
        );
    }
    // the 3D lattice: D3Q19 moves 152 B a cell and step in f32 (19 reads and 19
    // writes of 4 B), 304 in f64
    for (n, f64_too) in [(256usize, true), (400, false)] {
        let need = CudaEngine::<f32>::bytes_for(n * n * n, (19, 3), None) as f64;
        if need > 0.6 * free as f64 {
            continue;
        }
        let mut e = CudaEngine::<f32>::new_with(duct3(n), ordinal, super::CudaOptions::default())?;
        let s3 = (steps / 4).max(5);
        for block in [64, 128, 256] {
            e.set_block(block);
            let m = fluid3_mlups(&mut e, s3, reps)?;
            let gbs = m * 152.0 / 1e3;
            println!(
                "stream_collide3 f32 duct {n}^3 block {block:>3}: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
                100.0 * gbs / bw
            );
        }
        drop(e);
        if f64_too {
            let mut e =
                CudaEngine::<f64>::new_with(duct3(n), ordinal, super::CudaOptions::default())?;
            let m = fluid3_mlups(&mut e, s3, reps)?;
            let gbs = m * 304.0 / 1e3;
            println!(
                "stream_collide3 f64 duct {n}^3 block 128: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
                100.0 * gbs / bw
            );
        }
    }
    // the card-filling 3D lattice: the largest cube (a multiple of 32) in 55 %
    // of the free memory, at rest (no host copy of its f)
    {
        let fits = |n: usize| {
            (CudaEngine::<f32>::bytes_for(n * n * n, (19, 3), None) as f64) < 0.55 * free as f64
        };
        let n = (1..64).map(|k| 32 * k).take_while(|&n| fits(n)).last();
        if let Some(n) = n.filter(|&n| n > 400) {
            let mut e = CudaEngine::<f32>::new_filled(duct3_params(n), ordinal)?;
            let s3 = (steps / 8).max(5);
            for block in [128, 256] {
                e.set_block(block);
                let m = fluid3_mlups(&mut e, s3, reps)?;
                let gbs = m * 152.0 / 1e3;
                println!(
                    "stream_collide3 f32 duct {n}^3 (card-filling, {:.0} % of the free memory) block {block:>3}: {m:8.0} MLUPS  {gbs:6.0} GB/s effective  {:5.1} % of copy",
                    100.0 * CudaEngine::<f32>::bytes_for(n * n * n, (19, 3), None) as f64 / free as f64,
                    100.0 * gbs / bw
                );
            }
        }
    }
    Ok(())
}
