#include "harness.h"

static int current_failed;
int hpt_passed, hpt_failed;

void hpt_fail(void)
{
    current_failed = 1;
}

void hpt_run(const char *name, void (*fn)(void))
{
    current_failed = 0;
    fn();
    if (current_failed) {
        hpt_failed++;
        fprintf(stderr, "FAIL %s\n", name);
    } else {
        hpt_passed++;
    }
}
