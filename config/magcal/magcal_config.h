/* SPDX-License-Identifier: Apache-2.0 */
/*
 * Build-time configuration of magcal for builds without CMake (a plain
 * Makefile: make/magcal.mk; vendor IDEs; PlatformIO): put config/ on the
 * include path beside include/. A CMake build generates its own
 * magcal/magcal_config.h from cmake/magcal_config.h.in instead; with the
 * default options of a firmware build (MAGCAL_SCALAR=float,
 * MAGCAL_MAX_MODEL=18, MAGCAL_MAX_TERMS=0, MAGCAL_IGRF_MAX_DEGREE=13,
 * MAGCAL_IGRF_FIRST_EPOCH=1900) the two agree, version included (test
 * integration_default_config; the top-level host build compiles the term
 * states in, MAGCAL_MAX_TERMS=12, and the test defines
 * MAGCAL_MAX_TERM_STATES_COMPILED to match).
 *
 * Other options, as littlefs does with LFS_CONFIG: write a header that
 * defines any of MAGCAL_REAL_IS_DOUBLE, MAGCAL_MAX_MODEL,
 * MAGCAL_MAX_TERM_STATES_COMPILED, MAGCAL_MAX_STATES (older name of the
 * largest model when the other two are not given), MAGCAL_IGRF_MAX_DEGREE,
 * MAGCAL_IGRF_FIRST_EPOCH (macros only, no
 * typedef), and compile everything, library and application alike, with
 *     -DMAGCAL_CONFIG_HEADER=my_magcal_config.h
 * (the file name without quotes; the header must be on the include path).
 * What it does not define keeps the default below. The version is always
 * this file's.
 */
#ifndef MAGCAL_DEFAULT_CONFIG_H
#define MAGCAL_DEFAULT_CONFIG_H

#ifdef MAGCAL_CONFIG_HEADER
#define MAGCAL_CONFIG_STR_(x) #x
#define MAGCAL_CONFIG_STR(x) MAGCAL_CONFIG_STR_(x)
#include MAGCAL_CONFIG_STR(MAGCAL_CONFIG_HEADER)
#endif

/* The version: the same numbers as project(VERSION) in CMakeLists.txt
 * (checked by the test above); see cmake/magcal_config.h.in. */
/** Library version, major part (incompatible API or persisted-format changes). */
#define MAGCAL_VERSION_MAJOR 0u
/** Library version, minor part (compatible additions; before 1.0, any change). */
#define MAGCAL_VERSION_MINOR 2u
/** Library version, patch part (fixes only). */
#define MAGCAL_VERSION_PATCH 0u
/** The version as one integer, (MAJOR << 16) | (MINOR << 8) | PATCH: 0.2.0 is
 *  0x000200u, so a user can write `#if MAGCAL_VERSION >= 0x000200u`. */
#define MAGCAL_VERSION ((MAGCAL_VERSION_MAJOR << 16) | (MAGCAL_VERSION_MINOR << 8) | MAGCAL_VERSION_PATCH)
/** The version as text, "MAJOR.MINOR.PATCH"; also returned by magcal_version(). */
#define MAGCAL_VERSION_STRING "0.2.0"

/** 1 if magcal_real_t is double (float64), 0 if float (float32). */
#ifndef MAGCAL_REAL_IS_DOUBLE
#define MAGCAL_REAL_IS_DOUBLE 0
#endif

/** Term states compiled in (0, 3, 6, 9 or 12: temperature and auxiliary-input
 *  terms, 3 states each; docs/temperature.md). */
#ifndef MAGCAL_MAX_TERM_STATES_COMPILED
#define MAGCAL_MAX_TERM_STATES_COMPILED 0
#endif

/** Largest model compiled in (9, 12 or 18 states). */
#ifndef MAGCAL_MAX_MODEL
#ifdef MAGCAL_MAX_STATES
#define MAGCAL_MAX_MODEL (MAGCAL_MAX_STATES - MAGCAL_MAX_TERM_STATES_COMPILED)
#else
#define MAGCAL_MAX_MODEL 18
#endif
#endif

/** Largest number of filter states compiled in: MAGCAL_MAX_MODEL +
 *  MAGCAL_MAX_TERM_STATES_COMPILED. */
#ifndef MAGCAL_MAX_STATES
#define MAGCAL_MAX_STATES (MAGCAL_MAX_MODEL + MAGCAL_MAX_TERM_STATES_COMPILED)
#endif

/** Largest IGRF degree in the compiled coefficient table (1..13). */
#ifndef MAGCAL_IGRF_MAX_DEGREE
#define MAGCAL_IGRF_MAX_DEGREE 13
#endif

/** First IGRF epoch in the compiled coefficient table (1900, 1905, ..., 2025). */
#ifndef MAGCAL_IGRF_FIRST_EPOCH
#define MAGCAL_IGRF_FIRST_EPOCH 1900
#endif

#if (MAGCAL_REAL_IS_DOUBLE != 0) && (MAGCAL_REAL_IS_DOUBLE != 1)
#error "MAGCAL_REAL_IS_DOUBLE must be 0 or 1"
#endif
#if (MAGCAL_MAX_TERM_STATES_COMPILED != 0) && (MAGCAL_MAX_TERM_STATES_COMPILED != 3) &&                          \
    (MAGCAL_MAX_TERM_STATES_COMPILED != 6) && (MAGCAL_MAX_TERM_STATES_COMPILED != 9) &&                          \
    (MAGCAL_MAX_TERM_STATES_COMPILED != 12)
#error "MAGCAL_MAX_TERM_STATES_COMPILED must be 0, 3, 6, 9 or 12"
#endif
#if (MAGCAL_MAX_MODEL != 9) && (MAGCAL_MAX_MODEL != 12) && (MAGCAL_MAX_MODEL != 18)
#error "MAGCAL_MAX_STATES must be 9, 12 or 18 (the largest model) plus MAGCAL_MAX_TERM_STATES_COMPILED"
#endif
#if MAGCAL_MAX_STATES != MAGCAL_MAX_MODEL + MAGCAL_MAX_TERM_STATES_COMPILED
#error "MAGCAL_MAX_STATES must be MAGCAL_MAX_MODEL + MAGCAL_MAX_TERM_STATES_COMPILED"
#endif
#if (MAGCAL_IGRF_MAX_DEGREE < 1) || (MAGCAL_IGRF_MAX_DEGREE > 13)
#error "MAGCAL_IGRF_MAX_DEGREE must be 1..13"
#endif
#if (MAGCAL_IGRF_FIRST_EPOCH < 1900) || (MAGCAL_IGRF_FIRST_EPOCH > 2025) || ((MAGCAL_IGRF_FIRST_EPOCH % 5) != 0)
#error "MAGCAL_IGRF_FIRST_EPOCH must be 1900, 1905, ..., 2025"
#endif

/** The scalar type of every real-valued argument and state. */
#if MAGCAL_REAL_IS_DOUBLE
typedef double magcal_real_t;
#else
typedef float magcal_real_t;
#endif

#endif /* MAGCAL_DEFAULT_CONFIG_H */
