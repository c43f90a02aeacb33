/* Keep the binaries loadable on glibc 2.17 (the manylinux2014 floor).
 *
 * glibc 2.27 and 2.29 gave the libm functions below new default symbol versions (new code
 * without the old SVID error handling); a library linked against a newer glibc then requires
 * GLIBC_2.27 / GLIBC_2.29 and does not load on older systems. glibc keeps the original
 * versions of these symbols, with the same results for the arguments used here, so every
 * reference is bound to them instead. Functions not used by the model leave no trace.
 *
 * The build forces this header into every translation unit of a Linux binary (-include); it
 * is not part of the FMU's sources/, whose users build with their own toolchain. The build
 * checks the symbol versions the linked library requires (fsigc/fmu/build.py). */
#ifndef FSIGC_GLIBC_FLOOR_H
#define FSIGC_GLIBC_FLOOR_H

#include <math.h> /* defines __GLIBC__ on glibc */

#if defined(__GLIBC__) && (defined(__x86_64__) || defined(__aarch64__))
#if defined(__x86_64__)
#define FSIGC_GLIBC_BASE "GLIBC_2.2.5"
#else
#define FSIGC_GLIBC_BASE "GLIBC_2.17"
#endif
#define FSIGC_OLD_VERSION(f) __asm__(".symver " #f "," #f "@" FSIGC_GLIBC_BASE)
FSIGC_OLD_VERSION(exp);
FSIGC_OLD_VERSION(exp2);
FSIGC_OLD_VERSION(log);
FSIGC_OLD_VERSION(log2);
FSIGC_OLD_VERSION(pow);
FSIGC_OLD_VERSION(expf);
FSIGC_OLD_VERSION(exp2f);
FSIGC_OLD_VERSION(logf);
FSIGC_OLD_VERSION(log2f);
FSIGC_OLD_VERSION(powf);
#undef FSIGC_OLD_VERSION
#undef FSIGC_GLIBC_BASE
#endif

#endif /* FSIGC_GLIBC_FLOOR_H */
