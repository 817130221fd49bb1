/* The CPU's own 256-bit FMA peak, the ceiling `uvo bench`'s figures are
 * compared with beside lavapipe's (issue: a conv at N GFLOP/s means little
 * without what the cores can do). Every thread runs independent chains of
 * AVX2 FMAs on registers only (no memory traffic), long enough to hide the
 * FMA latency; the best of several runs is reported, as JSON:
 *
 *   gcc -O2 -mavx2 -mfma -pthread tools/fma_probe.c -o fma_probe && ./fma_probe [THREADS]
 *
 * {"cpu_fma_gflops": G, "threads": T, "width_bits": 256, "runs": R}
 * On a CPU without AVX2/FMA it prints "cpu_fma_gflops": null. */
#include <immintrin.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include <unistd.h>

#define CHAINS 12
#define ITERS 20000000L

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static volatile float sink;

#define STEP(x) x = _mm256_fmadd_ps(x, a, b)

__attribute__((target("avx2,fma"))) static void *chains(void *arg) {
    (void)arg;
    const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
    /* CHAINS independent accumulators, each in a register of its own. */
    __m256 c0 = _mm256_set1_ps(0), c1 = _mm256_set1_ps(1), c2 = _mm256_set1_ps(2), c3 = _mm256_set1_ps(3);
    __m256 c4 = _mm256_set1_ps(4), c5 = _mm256_set1_ps(5), c6 = _mm256_set1_ps(6), c7 = _mm256_set1_ps(7);
    __m256 c8 = _mm256_set1_ps(8), c9 = _mm256_set1_ps(9), c10 = _mm256_set1_ps(10), c11 = _mm256_set1_ps(11);
    for (long i = 0; i < ITERS; i++) {
        STEP(c0); STEP(c1); STEP(c2); STEP(c3); STEP(c4); STEP(c5);
        STEP(c6); STEP(c7); STEP(c8); STEP(c9); STEP(c10); STEP(c11);
    }
    __m256 s = _mm256_add_ps(_mm256_add_ps(_mm256_add_ps(c0, c1), _mm256_add_ps(c2, c3)),
                             _mm256_add_ps(_mm256_add_ps(c4, c5), _mm256_add_ps(c6, c7)));
    s = _mm256_add_ps(s, _mm256_add_ps(_mm256_add_ps(c8, c9), _mm256_add_ps(c10, c11)));
    float v[8];
    _mm256_storeu_ps(v, s);
    sink = v[0];
    return NULL;
}

int main(int argc, char **argv) {
    long threads = argc > 1 ? strtol(argv[1], NULL, 10) : sysconf(_SC_NPROCESSORS_ONLN);
    if (threads < 1 || threads > 1024) {
        fprintf(stderr, "fma_probe: THREADS must be 1..1024, got %s\n", argv[1]);
        return 2;
    }
    __builtin_cpu_init();
    if (!__builtin_cpu_supports("avx2") || !__builtin_cpu_supports("fma")) {
        printf("{\"cpu_fma_gflops\": null, \"threads\": %ld, \"width_bits\": 256, \"runs\": 0}\n", threads);
        return 0;
    }
    const int runs = 5;
    double best = 0;
    pthread_t *t = malloc(sizeof(pthread_t) * threads);
    for (int r = 0; r < runs; r++) {
        double t0 = now();
        for (long i = 0; i < threads; i++) pthread_create(&t[i], NULL, chains, NULL);
        for (long i = 0; i < threads; i++) pthread_join(t[i], NULL);
        double secs = now() - t0;
        /* 8 lanes x 2 flops per FMA. */
        double gflops = (double)threads * ITERS * CHAINS * 8 * 2 / secs / 1e9;
        if (gflops > best) best = gflops;
    }
    free(t);
    printf("{\"cpu_fma_gflops\": %.2f, \"threads\": %ld, \"width_bits\": 256, \"runs\": %d}\n", best, threads, runs);
    return 0;
}
