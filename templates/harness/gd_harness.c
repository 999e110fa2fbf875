/* gd_harness.c - the verification runner: reads quantized inputs from files, runs the
 * generated model, writes every output (and with GD_LAYER_DUMP every layer) to files.
 *
 * Files live in the working directory: gd_run.cfg holds two little-endian int32
 * (number of samples, dump layers 0/1); sample s reads in<s>_<i>.bin and writes
 * out<s>_<i>.bin, and layer k of sample 0 goes to layer<k>.bin. On the host the files
 * are read with stdio; on QEMU (GD_SEMIHOSTING) through ARM semihosting. Exit code 0 when
 * every step succeeded, 2 for a file error, 3 for a guard-word fault (debug builds).
 */
#include <stddef.h>
#include <stdint.h>

#include "gd_model.h"

#if defined(GD_SEMIHOSTING)
#include "semihost.h"

static int io_read(const char *path, void *buf, size_t n)
{
    int h = sh_open(path, 0), missing;
    if (h < 0) {
        return -1;
    }
    missing = sh_read(h, buf, n);
    sh_close(h);
    return missing == 0 ? 0 : -1;
}

static int io_write(const char *path, const void *buf, size_t n)
{
    int h = sh_open(path, 1), missing;
    if (h < 0) {
        return -1;
    }
    missing = sh_write(h, buf, n);
    sh_close(h);
    return missing == 0 ? 0 : -1;
}

static void io_print(const char *text)
{
    sh_write0(text);
}
#else
#include <stdio.h>

static int io_read(const char *path, void *buf, size_t n)
{
    FILE *f = fopen(path, "rb");
    size_t got;
    if (f == NULL) {
        return -1;
    }
    got = fread(buf, 1, n, f);
    fclose(f);
    return got == n ? 0 : -1;
}

static int io_write(const char *path, const void *buf, size_t n)
{
    FILE *f = fopen(path, "wb");
    size_t put;
    if (f == NULL) {
        return -1;
    }
    put = fwrite(buf, 1, n, f);
    fclose(f);
    return put == n ? 0 : -1;
}

static void io_print(const char *text)
{
    fputs(text, stdout);
}
#endif

static const int32_t input_sizes[GD_NUM_INPUTS] = GD_INPUT_SIZES;
static const int32_t output_sizes[GD_NUM_OUTPUTS] = GD_OUTPUT_SIZES;

/* "prefix<a>_<b>.bin" or "prefix<a>.bin" (b < 0) into buf, without stdio. */
static void file_name(char *buf, const char *prefix, int a, int b)
{
    char digits[12];
    int n, k = 0;
    while (*prefix != '\0') {
        buf[k++] = *prefix++;
    }
    for (n = 0; n < 2; ++n) {
        int v = (n == 0) ? a : b, d = 0;
        if (v < 0) {
            break;
        }
        if (n == 1) {
            buf[k++] = '_';
        }
        do {
            digits[d++] = (char)('0' + v % 10);
            v /= 10;
        } while (v != 0);
        while (d > 0) {
            buf[k++] = digits[--d];
        }
    }
    buf[k++] = '.';
    buf[k++] = 'b';
    buf[k++] = 'i';
    buf[k++] = 'n';
    buf[k] = '\0';
}

static int dump_sample = 0;
static int dump_enabled = 0;
static int dump_failed = 0;

#if defined(GD_LAYER_DUMP)
void gd_layer_dump(int layer, const char *tensor, const int8_t *data, int32_t count)
{
    char name[48];
    (void)tensor;
    if (!dump_enabled || dump_sample != 0) {
        return;
    }
    file_name(name, "layer", layer, -1);
    if (io_write(name, data, (size_t)count) != 0) {
        dump_failed = 1;
    }
}
#endif

int main(void)
{
    int32_t cfg[2];
    char name[48];
    int s, i, rc;
    if (io_read("gd_run.cfg", cfg, sizeof(cfg)) != 0) {
        io_print("harness: cannot read gd_run.cfg\n");
        return 2;
    }
    dump_enabled = cfg[1];
    if (gd_model_init() != 0) {
        return 3;
    }
    for (s = 0; s < cfg[0]; ++s) {
        dump_sample = s;
        for (i = 0; i < GD_NUM_INPUTS; ++i) {
            file_name(name, "in", s, i);
            if (io_read(name, gd_model_input(i), (size_t)input_sizes[i]) != 0) {
                io_print("harness: cannot read an input file\n");
                return 2;
            }
        }
        rc = gd_model_run();
        if (rc != 0) {
            io_print("harness: guard words around an arena were overwritten\n");
            return 3;
        }
        for (i = 0; i < GD_NUM_OUTPUTS; ++i) {
            file_name(name, "out", s, i);
            if (io_write(name, gd_model_output(i), (size_t)output_sizes[i]) != 0) {
                io_print("harness: cannot write an output file\n");
                return 2;
            }
        }
    }
    if (dump_failed) {
        return 2;
    }
    io_print("harness: done\n");
    return 0;
}
