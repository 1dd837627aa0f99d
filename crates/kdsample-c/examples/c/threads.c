/* threads.c: one tree queried from several POSIX threads at once. Each thread traces every ray of the
 * standard view one by one (closest hit, then occlusion from the hit's leaf) and compares its answers
 * with one batch call's; prints  threads=T rays=N mismatches=M  and exits 1 on any mismatch.
 *
 *   cc -O2 threads.c $(pkg-config --cflags --libs kdsample) -lpthread -o threads */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kdsample.h"

enum { THREADS = 4 };

struct job {
  const KdsTree *tree;
  const KdsView *view;
  const KdsRay *rays;
  const KdsHit *want;
  const uint8_t *want_blocked;
  size_t n, first, mismatches;
};

static void *trace(void *arg) {
  struct job *j = arg;
  /* Each thread starts at another ray so that all of them hit the tree's nodes at once. */
  for (size_t k = 0; k < j->n; k++) {
    size_t i = (j->first + k) % j->n;
    KdsHit h;
    if (kds_intersect1(j->tree, &j->rays[i], &h) != KDS_OK || memcmp(&h, &j->want[i], sizeof h) != 0) {
      j->mismatches++;
      continue;
    }
    if (h.geom_id == KDS_INVALID_ID) continue;
    KdsRay s;
    uint8_t b = 2;
    kds_view_shadow_ray(j->view, &j->rays[i], &h, &s);
    if (kds_occluded1_from(j->tree, &s, h.start_leaf, &b) != KDS_OK || b != j->want_blocked[i]) j->mismatches++;
  }
  return NULL;
}

int main(int argc, char **argv) {
  const char *mesh = argc > 1 ? argv[1] : "builtin:mountain:6";
  unsigned size = argc > 2 ? (unsigned)strtoul(argv[2], NULL, 10) : 128;
  KdsScene *scene = NULL;
  KdsTree *tree = NULL;
  if (kds_scene_new(&scene) || kds_scene_add_file(scene, mesh, NULL) || kds_scene_build(scene, NULL, &tree)) {
    fprintf(stderr, "threads: %s: %s\n", mesh, kds_last_error());
    return 1;
  }
  kds_scene_release(scene);
  KdsView view;
  kds_standard_view(tree, KDS_UP_Y, size, size, &view);
  size_t n = (size_t)size * size;
  KdsRay *rays = malloc(n * sizeof *rays), *shadows = malloc(n * sizeof *shadows);
  KdsHit *want = malloc(n * sizeof *want);
  uint8_t *blocked = calloc(n, 1);
  uint32_t *starts = malloc(n * sizeof *starts);
  if (!rays || !shadows || !want || !blocked || !starts) return 1;
  for (unsigned y = 0; y < size; y++)
    for (unsigned x = 0; x < size; x++) kds_view_primary_ray(&view, x, y, &rays[(size_t)y * size + x]);
  /* The answers of one batch call on all cores. */
  if (kds_intersect(tree, rays, n, want, KDS_BATCH_DEFAULT, 0) != KDS_OK) return 1;
  for (size_t i = 0; i < n; i++) {
    starts[i] = want[i].start_leaf;
    if (want[i].geom_id == KDS_INVALID_ID) shadows[i] = rays[i], shadows[i].tnear = 1, shadows[i].tfar = 0; /* a miss */
    else kds_view_shadow_ray(&view, &rays[i], &want[i], &shadows[i]);
  }
  if (kds_occluded_from(tree, shadows, starts, n, blocked, 0) != KDS_OK) return 1;

  pthread_t th[THREADS];
  struct job jobs[THREADS];
  for (int t = 0; t < THREADS; t++) {
    jobs[t] = (struct job){tree, &view, rays, want, blocked, n, (size_t)t * n / THREADS, 0};
    if (pthread_create(&th[t], NULL, trace, &jobs[t]) != 0) return 1;
  }
  size_t mismatches = 0;
  for (int t = 0; t < THREADS; t++) {
    pthread_join(th[t], NULL);
    mismatches += jobs[t].mismatches;
  }
  printf("threads=%d rays=%zu mismatches=%zu\n", THREADS, n, mismatches);
  free(rays), free(shadows), free(want), free(blocked), free(starts);
  kds_tree_release(tree);
  return mismatches != 0;
}
