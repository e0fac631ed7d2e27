/* A tiny assert harness: CHECK* record a failure and carry on, so one run
 * reports every broken check; a test passes when none of its checks failed. */
#ifndef HP_HARNESS_H
#define HP_HARNESS_H

#include <stdio.h>

void hpt_fail(void);
void hpt_run(const char *name, void (*fn)(void));

#define CHECK(cond)                                                           \
    do {                                                                      \
        if (!(cond)) {                                                        \
            fprintf(stderr, "%s:%d: CHECK(%s) failed\n", __FILE__, __LINE__, #cond); \
            hpt_fail();                                                       \
        }                                                                     \
    } while (0)

#define CHECK_EQ(a, b)                                                        \
    do {                                                                      \
        long long a_ = (long long)(a), b_ = (long long)(b);                   \
        if (a_ != b_) {                                                       \
            fprintf(stderr, "%s:%d: %s == %s failed: %lld != %lld\n", __FILE__, \
                    __LINE__, #a, #b, a_, b_);                                \
            hpt_fail();                                                       \
        }                                                                     \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                 \
    do {                                                                      \
        double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);        \
        if (!(a_ - b_ <= t_ && b_ - a_ <= t_)) {                              \
            fprintf(stderr, "%s:%d: |%s - %s| <= %s failed: %.6f vs %.6f (tol %.6f)\n", \
                    __FILE__, __LINE__, #a, #b, #tol, a_, b_, t_);            \
            hpt_fail();                                                       \
        }                                                                     \
    } while (0)

#define RUN(fn) hpt_run(#fn, fn)

#endif
