#!/usr/bin/env python3
"""Compiles kernels/all.cu to PTX for compute_61 (Pascal: the GeForce GTX 10
series) with CUDA 12's NVRTC, loaded through ctypes; build.rs runs it.

    python3 scripts/ptx61.py LIBNVRTC KERNELS_DIR OUT.ptx

NVRTC brings no C library headers: kernels/common.cuh and params.h define what
they need under __CUDACC_RTC__. Exit status 1 with NVRTC's log on a compile
error."""
import ctypes
import os
import sys


def main():
    lib, src_dir, out = sys.argv[1:4]
    nv = ctypes.CDLL(lib)
    nv.nvrtcGetErrorString.restype = ctypes.c_char_p
    prog = ctypes.c_void_p()
    src = open(os.path.join(src_dir, "all.cu"), "rb").read()

    def check(r, what):
        if r != 0:
            sys.exit(f"ptx61: {what}: {nv.nvrtcGetErrorString(r).decode()}")

    check(nv.nvrtcCreateProgram(ctypes.byref(prog), src, b"all.cu", 0, None, None), "nvrtcCreateProgram")
    opts = [b"--gpu-architecture=compute_61", b"-I" + os.path.abspath(src_dir).encode(), b"--std=c++17"]
    r = nv.nvrtcCompileProgram(prog, len(opts), (ctypes.c_char_p * len(opts))(*opts))
    n = ctypes.c_size_t()
    nv.nvrtcGetProgramLogSize(prog, ctypes.byref(n))
    log = ctypes.create_string_buffer(n.value)
    nv.nvrtcGetProgramLog(prog, log)
    text = log.value.decode(errors="replace")
    # (NVRTC 12 warns that pre-sm_75 targets are deprecated: that is the point)
    lines = [l for l in text.splitlines() if l.strip() and "are deprecated" not in l]
    if r != 0:
        sys.stderr.write("\n".join(lines) + "\n")
        sys.exit(1)
    if lines:
        sys.stderr.write("\n".join(lines) + "\n")
    check(nv.nvrtcGetPTXSize(prog, ctypes.byref(n)), "nvrtcGetPTXSize")
    ptx = ctypes.create_string_buffer(n.value)
    check(nv.nvrtcGetPTX(prog, ptx), "nvrtcGetPTX")
    with open(out, "wb") as f:
        f.write(ptx.value)


if __name__ == "__main__":
    main()
