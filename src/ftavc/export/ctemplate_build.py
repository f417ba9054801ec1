"""Build and self-test templates of the exported loop: ``selftest.c``, ``Makefile``,
``CMakeLists.txt`` (``string.Template``; :mod:`ftavc.export.codegen` fills them)."""

from __future__ import annotations

SELFTEST_C = r"""/* Self-test of $name: replays vectors.txt (inputs and outputs of the Python
 * runtime, recorded at export time) and checks commands, residuals and mode sequence.
 * Usage: ./ftavc_selftest [vectors.txt]. Exit 0: pass. */
#include "ftavc_loop.h"
#include <math.h>
#include <stdio.h>
#include <string.h>

#define TOL $tol  /* max |error| / max |reference| over the record ($precision) */

static int read_row(FILE *f, double *a, int n)
{
    int i;
    for (i = 0; i < n; ++i)
        if (fscanf(f, "%lf", &a[i]) != 1)
            return 0;
    return 1;
}

int main(int argc, char **argv)
{
    static ftavc_state s;
    const char *path = argc > 1 ? argv[1] : "vectors.txt";
    FILE *f = fopen(path, "r");
    char magic[32];
    long n, k;
    int ny, nd, nu, nz, mode_bad = 0;
    double umax, cmax, eu = 0.0, ec = 0.0;
    double y[FTAVC_NY], d[FTAVC_DIM(FTAVC_ND)], u[FTAVC_NU], uref[FTAVC_NU];
    double cref[FTAVC_NZ], mref;
    if (!f) {
        fprintf(stderr, "cannot open %s\n", path);
        return 2;
    }
    if (fscanf(f, "%31s %ld %d %d %d %d %lf %lf", magic, &n, &ny, &nd, &nu, &nz, &umax,
               &cmax) != 8 || strcmp(magic, "ftavc-vectors") != 0 || ny != FTAVC_NY
        || nd != FTAVC_ND || nu != FTAVC_NU || nz != FTAVC_NZ) {
        fprintf(stderr, "%s: not a vector file of this loop\n", path);
        return 2;
    }
    ftavc_init(&s);
    for (k = 0; k < n; ++k) {
        int i;
        if (!read_row(f, y, ny) || !read_row(f, d, nd) || !read_row(f, uref, nu)
            || !read_row(f, &mref, 1) || !read_row(f, cref, nz)) {
            fprintf(stderr, "%s: truncated at sample %ld\n", path, k);
            return 2;
        }
        ftavc_step(&s, y, nd ? d : NULL, u);
        for (i = 0; i < nu; ++i)
            if (fabs(u[i] - uref[i]) > eu)
                eu = fabs(u[i] - uref[i]);
        for (i = 0; i < nz; ++i)
            if (fabs(ftavc_residual(&s, i) - cref[i]) > ec)
                ec = fabs(ftavc_residual(&s, i) - cref[i]);
        if (ftavc_mode_code(&s) != (int)mref)
            mode_bad += 1;
    }
    fclose(f);
    eu /= umax > 0 ? umax : 1.0;
    ec /= cmax > 0 ? cmax : 1.0;
    printf("%s: %ld samples, %lld switches, relative error u %.3g residual %.3g "
           "(tolerance %.3g), mode mismatches %d\n", ftavc_name(), n,
           (long long)ftavc_n_switches(&s), eu, ec, TOL, mode_bad);
    printf("state %lu bytes, constants %lu bytes\n", (unsigned long)ftavc_state_size(),
           (unsigned long)ftavc_const_size());
    if (eu > TOL || ec > TOL || mode_bad) {
        printf("FAIL\n");
        return 1;
    }
    printf("PASS\n");
    return 0;
}
"""

MAKEFILE = r"""# Build the exported loop $name: static library, shared library, self-test.
#   make            libftavc_loop.a and the self-test
#   make check      run the self-test on vectors.txt
#   make shared     libftavc_loop.so (for ctypes / ftavc.export.CRuntime)
CC ?= cc
CFLAGS ?= -O2
CFLAGS += -std=c99 -Wall -Wextra -Werror
LDLIBS = -lm
SRC = ftavc_loop.c ftavc_data.c

all: libftavc_loop.a ftavc_selftest

libftavc_loop.a: $$(SRC:.c=.o)
	$$(AR) rcs $$@ $$^

%.o: %.c ftavc_loop.h ftavc_data.h
	$$(CC) $$(CFLAGS) -c $$< -o $$@

ftavc_selftest: selftest.c libftavc_loop.a
	$$(CC) $$(CFLAGS) selftest.c libftavc_loop.a $$(LDLIBS) -o $$@

shared: libftavc_loop.so
libftavc_loop.so: $$(SRC) ftavc_loop.h ftavc_data.h
	$$(CC) $$(CFLAGS) -fPIC -shared $$(SRC) $$(LDLIBS) -o $$@

check: ftavc_selftest
	./ftavc_selftest vectors.txt

clean:
	rm -f *.o libftavc_loop.a libftavc_loop.so ftavc_selftest

.PHONY: all shared check clean
"""

CMAKE = r"""# Build the exported loop $name (static library + self-test; ctest runs it).
cmake_minimum_required(VERSION 3.10)
project(ftavc_loop C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_library(ftavc_loop STATIC ftavc_loop.c ftavc_data.c)
target_include_directories(ftavc_loop PUBLIC $${CMAKE_CURRENT_SOURCE_DIR})
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(ftavc_loop PRIVATE -Wall -Wextra -Werror)
endif()
find_library(M_LIB m)
if(M_LIB)
  target_link_libraries(ftavc_loop PUBLIC $${M_LIB})
endif()
add_executable(ftavc_selftest selftest.c)
target_link_libraries(ftavc_selftest ftavc_loop)
enable_testing()
add_test(NAME selftest COMMAND ftavc_selftest $${CMAKE_CURRENT_SOURCE_DIR}/vectors.txt)
"""
