/* semihost.h - ARM semihosting calls (bkpt 0xAB) for QEMU: console, host files, exit code. */
#ifndef GD_SEMIHOST_H
#define GD_SEMIHOST_H

#include <stddef.h>
#include <stdint.h>

void sh_write0(const char *text);                       /* text to the host console */
void sh_print_int(const char *label, long value);       /* "label value\n" */
int sh_open(const char *path, int write);                /* host file handle, -1 on failure */
int sh_read(int handle, void *buf, size_t n);            /* bytes NOT read (0 = all read) */
int sh_write(int handle, const void *buf, size_t n);     /* bytes NOT written */
void sh_close(int handle);
void sh_exit(int code);                                  /* ends QEMU with this exit code */

#endif
