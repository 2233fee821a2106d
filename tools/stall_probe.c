// The host's own timing noise, for reading `dorsal bench`'s p99 on a shared VM: the same fixed
// work (arithmetic and memory traffic in a 1 MiB table) per iteration, 520 iterations like the
// bench's 520 frames, and the median, p99 and largest iteration wall times, milliseconds.
//
//   gcc -O2 -o /tmp/stall_probe tools/stall_probe.c
//   taskset -c 1 /tmp/stall_probe 1500000     # about 1.8 ms per iteration on the 2-core VM
//
// Every iteration does the same work, so any spread in its times is the machine's.
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

enum { ITERATIONS = 520, TABLE_LEN = 1 << 18 };

static double now_ms(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec * 1e3 + t.tv_nsec / 1e6;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv) {
    if (argc != 2 || atol(argv[1]) <= 0) {
        fprintf(stderr, "usage: %s STEPS_PER_ITERATION (e.g. 1500000)\n", argv[0]);
        return 2;
    }
    long steps = atol(argv[1]);
    static float table[TABLE_LEN];
    static double ms[ITERATIONS];
    volatile double sink = 0.0;
    for (int i = 0; i < ITERATIONS; i++) {
        double t0 = now_ms();
        double acc = 0.0;
        for (long k = 0; k < steps; k++) {
            unsigned j = (unsigned)(k * 2654435761u) & (TABLE_LEN - 1);
            table[j] += 1.0f;
            acc += table[(j + 7) & (TABLE_LEN - 1)];
        }
        sink += acc;
        ms[i] = now_ms() - t0;
    }
    qsort(ms, ITERATIONS, sizeof ms[0], by_value);
    printf("iteration median %.3f ms, p99 %.3f ms, max %.3f ms\n", ms[ITERATIONS / 2],
           ms[(int)(0.99 * (ITERATIONS - 1))], ms[ITERATIONS - 1]);
    return sink < 0.0;
}
