/* bench.c: the cost of the C API per ray. On the standard view's rays of one tree, in one process,
 * A/B interleaved over rounds (A B, then B A): a C loop of single-ray calls against the library's own
 * loop over the same rays (kds_intersect with KDS_BATCH_ONE_BY_ONE on one thread: the Rust library's
 * single-ray query, ray after ray), for primary rays and for shadow rays from the hits' leaves; then
 * the batch call's rate on one thread and on all. Prints medians.
 *
 *   cc -O2 bench.c $(pkg-config --cflags --libs kdsample) -o bench
 *   ./bench dragon.ply [-s 1024] [-n 7] */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "kdsample.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

static double median(double *v, int n) {
  qsort(v, n, sizeof *v, cmp);
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

static const KdsTree *tree;
static const KdsRay *rays, *shadows;
static const uint32_t *starts;
static KdsHit *hits;
static uint8_t *blocked;
static size_t n, ns;

static double c_loop_primary(void) {
  double t0 = now();
  for (size_t i = 0; i < n; i++) kds_intersect1(tree, &rays[i], &hits[i]);
  return now() - t0;
}
static double lib_loop_primary(void) {
  double t0 = now();
  kds_intersect(tree, rays, n, hits, KDS_BATCH_ONE_BY_ONE, 1);
  return now() - t0;
}
static double c_loop_shadow(void) {
  double t0 = now();
  for (size_t i = 0; i < ns; i++) kds_occluded1_from(tree, &shadows[i], starts[i], &blocked[i]);
  return now() - t0;
}
static double lib_loop_shadow(void) {
  double t0 = now();
  kds_occluded_from(tree, shadows, starts, ns, blocked, 1);
  return now() - t0;
}

/* Median of time(B) / time(A) over rounds, A and B in turn (A first on even rounds), and each median. */
static void ab(const char *what, double (*a)(void), double (*b)(void), int rounds, size_t count) {
  double ta[64], tb[64], r[64];
  for (int k = 0; k < rounds; k++) {
    if (k % 2 == 0) ta[k] = a(), tb[k] = b();
    else tb[k] = b(), ta[k] = a();
    r[k] = tb[k] / ta[k];
  }
  double q = median(r, rounds), ma = median(ta, rounds), mb = median(tb, rounds);
  printf("%-8s C loop %7.2f Mrays/s   library loop %7.2f Mrays/s   C / library %.3f (median of %d pairs)\n", what,
         count / ma * 1e-6, count / mb * 1e-6, q, rounds);
}

int main(int argc, char **argv) {
  const char *mesh = NULL;
  unsigned size = 1024;
  int rounds = 7;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "-s") && i + 1 < argc) size = (unsigned)strtoul(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "-n") && i + 1 < argc) rounds = atoi(argv[++i]);
    else mesh = argv[i];
  }
  if (!mesh || rounds < 1 || rounds > 64 || size == 0) {
    fprintf(stderr, "usage: bench MESH [-s SIZE] [-n ROUNDS (1..64)]\n");
    return 2;
  }
  KdsScene *scene = NULL;
  KdsTree *t = NULL;
  if (kds_scene_new(&scene) || kds_scene_add_file(scene, mesh, NULL) || kds_scene_build(scene, NULL, &t)) {
    fprintf(stderr, "bench: %s\n", kds_last_error());
    return 1;
  }
  kds_scene_release(scene);
  tree = t;
  KdsView view;
  kds_standard_view(tree, KDS_UP_Y, size, size, &view);
  n = (size_t)size * size;
  KdsRay *r = malloc(n * sizeof *r), *s = malloc(n * sizeof *s);
  uint32_t *st = malloc(n * sizeof *st);
  hits = malloc(n * sizeof *hits);
  blocked = malloc(n);
  if (!r || !s || !st || !hits || !blocked) return 1;
  for (unsigned y = 0; y < size; y++)
    for (unsigned x = 0; x < size; x++) kds_view_primary_ray(&view, x, y, &r[(size_t)y * size + x]);
  rays = r;
  kds_intersect(tree, rays, n, hits, KDS_BATCH_DEFAULT, 0);
  for (size_t i = 0; i < n; i++)
    if (hits[i].geom_id != KDS_INVALID_ID) kds_view_shadow_ray(&view, &r[i], &hits[i], &s[ns]), st[ns++] = hits[i].start_leaf;
  shadows = s, starts = st;
  printf("bench: %s, %zu primary rays (%ux%u), %zu shadow rays, one thread unless said\n", mesh, n, size, size, ns);
  ab("primary", c_loop_primary, lib_loop_primary, rounds, n);
  ab("shadow", c_loop_shadow, lib_loop_shadow, rounds, ns);
  double one[64], all[64];
  for (int k = 0; k < rounds; k++) {
    double t0 = now();
    kds_intersect(tree, rays, n, hits, KDS_BATCH_DEFAULT, 1);
    double t1 = now();
    kds_intersect(tree, rays, n, hits, KDS_BATCH_DEFAULT, 0);
    one[k] = t1 - t0, all[k] = now() - t1;
  }
  printf("batch    packets, 1 thread %7.2f Mrays/s   all threads %7.2f Mrays/s\n", n / median(one, rounds) * 1e-6,
         n / median(all, rounds) * 1e-6);
  free(r), free(s), free(st), free(hits), free(blocked);
  kds_tree_release(t);
  return 0;
}
