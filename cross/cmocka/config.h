/* SPDX-License-Identifier: Apache-2.0 */
/* config.h for building Debian's cmocka 1.1.5 (src/cmocka.c) for the
 * bare-metal test images: newlib + librdimon on Cortex-M, picolibc on
 * RISC-V. Both provide malloc, printf, setjmp and a software signal(). No
 * clock on the target, so cmocka's timing is left out (no struct timespec),
 * and no thread-local storage. */
#define PACKAGE "cmocka"
#define VERSION "1.1.5"
#define HAVE_INTTYPES_H 1
#define HAVE_SIGNAL_H 1
#define HAVE_STDARG_H 1
#define HAVE_STDDEF_H 1
#define HAVE_STDINT_H 1
#define HAVE_STDIO_H 1
#define HAVE_STDLIB_H 1
#define HAVE_STRING_H 1
#define HAVE_SETJMP_H 1
#define HAVE_CALLOC 1
#define HAVE_EXIT 1
#define HAVE_FPRINTF 1
#define HAVE_SNPRINTF 1
#define HAVE_VSNPRINTF 1
#define HAVE_FREE 1
#define HAVE_LONGJMP 1
#define HAVE_MALLOC 1
#define HAVE_MEMCPY 1
#define HAVE_MEMSET 1
#define HAVE_PRINTF 1
#define HAVE_SETJMP 1
#define HAVE_SIGNAL 1
#define HAVE_STRCMP 1
#define HAVE_STRCPY 1
#define WORDS_SIZEOF_VOID_P 4
