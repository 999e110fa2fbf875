/* Reads "acc m shift" triples from stdin, prints gd_requantize(acc, m, shift) per line. */
#include <stdio.h>
#include "gd_common.h"

int main(void)
{
    long acc, m, shift;
    while (scanf("%ld %ld %ld", &acc, &m, &shift) == 3) {
        printf("%ld %ld %ld\n", (long)gd_requantize((int32_t)acc, (int32_t)m, (int32_t)shift),
               (long)gd_srdhm((int32_t)acc, (int32_t)m),
               (long)gd_rounding_divide_by_pot((int32_t)acc, (int32_t)(shift < 0 ? -shift : shift)));
    }
    return 0;
}
