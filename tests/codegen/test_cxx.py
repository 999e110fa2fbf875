"""A C++ application includes the generated headers and links against the generated C."""
from __future__ import annotations

import pytest

from gideon_deploy.codegen.toolchain import WARN_FLAGS, find_tool, run_tool

MAIN_CPP = r"""
#include <cstdio>
#include "tiny.h"
#include "gd_keypoints.h"

int main()
{
    if (tiny_init() != 0) { return 1; }
    for (int i = 0; i < TINY_NUM_INPUTS; ++i) {
        if (tiny_input(i) == nullptr) { return 2; }
    }
    if (tiny_run() != 0) { return 3; }
    for (int i = 0; i < TINY_NUM_OUTPUTS; ++i) {
        if (tiny_output(i) == nullptr) { return 4; }
    }
    gd_keypoint_t kp[1];
    const gd_kp_params_t params = {TINY_KP_HEIGHT, TINY_KP_WIDTH, TINY_KP_OFFSET, TINY_KP_RADIUS, TINY_KP_BORDER, 1};
    if (TINY_KP_ENABLED && tiny_gd_kp_detect(&params, tiny_output(TINY_KP_HEAT_OUTPUT), 127, kp) < 0) { return 5; }
    std::printf("%s %s\n", TINY_MODEL_NAME, TINY_KERNELS);
    return 0;
}
"""


@pytest.mark.cc
def test_a_cxx_caller_includes_the_header_and_links(tiny_untiled, tmp_path):
    build, _ = tiny_untiled
    objects = []
    for src in sorted((build / "c").glob("*.c")):   # BUILD/c: only the firmware C
        obj = tmp_path / f"{src.stem}.o"
        run_tool([find_tool("gcc"), *WARN_FLAGS, "-O1", f"-I{build / 'c'}", "-c", str(src),
                  "-o", str(obj)], what=f"build of {src.name}")
        objects.append(str(obj))
    main = tmp_path / "main.cpp"
    main.write_text(MAIN_CPP)
    exe = tmp_path / "app"
    run_tool([find_tool("g++"), "-std=c++11", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{build / 'c'}",
              str(main), *objects, "-o", str(exe), "-lm"], what="C++ build and link")
    out = run_tool([str(exe)], what="the C++ application")
    assert len(out.split()) == 2 and out.split()[1] == "portable"   # TINY_MODEL_NAME, TINY_KERNELS
