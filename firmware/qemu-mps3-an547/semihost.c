/* semihost.c - ARM semihosting (Arm DUI 0471/IHI 0096): operation in r0, argument block in r1,
 * trap with bkpt 0xAB on M-profile. QEMU runs with -semihosting and serves these calls. */
#include "semihost.h"

#define SYS_OPEN 0x01
#define SYS_CLOSE 0x02
#define SYS_WRITE0 0x04
#define SYS_WRITE 0x05
#define SYS_READ 0x06
#define SYS_EXIT_EXTENDED 0x20
#define ADP_STOPPED_APPLICATION_EXIT 0x20026

static int semihost_call(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void sh_write0(const char *text)
{
    semihost_call(SYS_WRITE0, (void *)text);
}

void sh_print_int(const char *label, long value)
{
    char buf[24];
    int i = (int)sizeof(buf) - 1;
    unsigned long mag = (value < 0) ? (unsigned long)(-(value + 1)) + 1u : (unsigned long)value;
    buf[i--] = '\0';
    buf[i--] = '\n';
    do {
        buf[i--] = (char)('0' + (int)(mag % 10u));
        mag /= 10u;
    } while (mag != 0u);
    if (value < 0) {
        buf[i--] = '-';
    }
    sh_write0(label);
    sh_write0(&buf[i + 1]);
}

int sh_open(const char *path, int write)
{
    uint32_t block[3];
    size_t len = 0;
    while (path[len] != '\0') {
        len++;
    }
    block[0] = (uint32_t)(uintptr_t)path;
    block[1] = write ? 5u : 1u; /* "wb" : "rb" */
    block[2] = (uint32_t)len;
    return semihost_call(SYS_OPEN, block);
}

int sh_read(int handle, void *buf, size_t n)
{
    uint32_t block[3];
    block[0] = (uint32_t)handle;
    block[1] = (uint32_t)(uintptr_t)buf;
    block[2] = (uint32_t)n;
    return semihost_call(SYS_READ, block);
}

int sh_write(int handle, const void *buf, size_t n)
{
    uint32_t block[3];
    block[0] = (uint32_t)handle;
    block[1] = (uint32_t)(uintptr_t)buf;
    block[2] = (uint32_t)n;
    return semihost_call(SYS_WRITE, block);
}

void sh_close(int handle)
{
    uint32_t block[1];
    block[0] = (uint32_t)handle;
    semihost_call(SYS_CLOSE, block);
}

void sh_exit(int code)
{
    uint32_t block[2];
    block[0] = ADP_STOPPED_APPLICATION_EXIT;
    block[1] = (uint32_t)code;
    semihost_call(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}
