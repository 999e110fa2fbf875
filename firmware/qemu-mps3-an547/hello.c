/* hello.c - QEMU bring-up check: prints through semihosting and exits with code 3. */
#include "semihost.h"

static volatile float scale = 1.5f;

int main(void)
{
    float x = scale * 2.0f;
    sh_write0("hello from the Cortex-M55\n");
    sh_print_int("fpu 1.5*2 = ", (long)x);
    return 3;
}
