/* Runs every suite and prints the closing line CI counts. */
#include <stdio.h>

extern int hpt_passed, hpt_failed;
void suite_frame(void);
void suite_link(void);
void suite_queue(void);
void suite_pid(void);
void suite_safety(void);
void suite_platform(void);

int main(void)
{
    suite_frame();
    suite_link();
    suite_queue();
    suite_pid();
    suite_safety();
    suite_platform();
    printf("%d passed, %d failed\n", hpt_passed, hpt_failed);
    return hpt_failed ? 1 : 0;
}
