/* Pass/fail bookkeeping shared by the C test programs (tests only; the core does no I/O). */
#ifndef SS_TEST_CHECK_H
#define SS_TEST_CHECK_H

#ifdef SS_USE_FLOAT
#define BUILD_NAME "float"
#else
#define BUILD_NAME "double"
#endif

/* Count one check; on failure print "FAIL [build] <message>". Returns ok. */
#if defined(__GNUC__)
__attribute__((format(printf, 2, 3)))
#endif
int check(int ok, const char *format, ...);

/* Print the closing "N passed, N failed" line; the program's exit code (0 when all passed). */
int check_summary(void);

#endif
