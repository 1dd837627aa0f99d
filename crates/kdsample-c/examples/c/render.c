/* render.c: a C renderer on kdsample's C API. Loads a mesh, builds a tree, traces the standard view
 * ray by ray (closest hit, then a shadow ray from the hit's leaf to the light), writes a PPM image and
 * prints one line a script can compare:  rays=N hits=H shadowed=S t_sum=T
 *
 *   cc -O2 render.c $(pkg-config --cflags --libs kdsample) -o render
 *   ./render bunny.ply -s 512 -o bunny.ppm          (-p 10 -r: a sampled, refined build) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kdsample.h"

static int fail(const char *what, KdsStatus st) {
  fprintf(stderr, "render: %s: %s (%s)\n", what, kds_last_error(), kds_status_name(st));
  return 1;
}

/* Writes the image to a temporary file beside `path`, then renames it: never half an image. */
static int write_ppm(const char *path, const unsigned char *rgb, unsigned w, unsigned h) {
  size_t n = strlen(path) + 8;
  char *tmp = malloc(n);
  if (!tmp) return 1;
  snprintf(tmp, n, "%s.tmp", path);
  FILE *f = fopen(tmp, "wb");
  int ok = f && fprintf(f, "P6\n%u %u\n255\n", w, h) > 0 && fwrite(rgb, 3, (size_t)w * h, f) == (size_t)w * h;
  if (f && fclose(f) != 0) ok = 0;
  if (ok && rename(tmp, path) != 0) ok = 0;
  if (!ok) {
    perror(path);
    remove(tmp);
  }
  free(tmp);
  return !ok;
}

int main(int argc, char **argv) {
  const char *mesh = NULL, *out = NULL;
  unsigned size = 256;
  KdsBuildOptions opts;
  kds_build_options_init(&opts);
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "-s") && i + 1 < argc) size = (unsigned)strtoul(argv[++i], NULL, 10);
    else if (!strcmp(argv[i], "-p") && i + 1 < argc) opts.sample_percent = strtod(argv[++i], NULL);
    else if (!strcmp(argv[i], "-r")) opts.refine = 1;
    else if (!strcmp(argv[i], "-o") && i + 1 < argc) out = argv[++i];
    else if (argv[i][0] != '-' && !mesh) mesh = argv[i];
    else {
      fprintf(stderr, "usage: render MESH [-s SIZE] [-p PERCENT [-r]] [-o OUT.ppm]\n");
      return 2;
    }
  }
  if (!mesh || size == 0) {
    fprintf(stderr, "usage: render MESH [-s SIZE] [-p PERCENT [-r]] [-o OUT.ppm]\n");
    return 2;
  }

  KdsScene *scene = NULL;
  KdsTree *tree = NULL;
  KdsStatus st;
  if ((st = kds_scene_new(&scene)) != KDS_OK) return fail("scene", st);
  if ((st = kds_scene_add_file(scene, mesh, NULL)) != KDS_OK) return fail("load", st);
  if ((st = kds_scene_build(scene, &opts, &tree)) != KDS_OK) return fail("build", st);
  kds_scene_release(scene);

  KdsTreeStats stats;
  kds_tree_stats(tree, &stats);
  KdsView view;
  if ((st = kds_standard_view(tree, KDS_UP_Y, size, size, &view)) != KDS_OK) return fail("view", st);

  unsigned char *rgb = calloc((size_t)size * size, 3);
  if (!rgb) return 1;
  size_t hits = 0, shadowed = 0;
  double t_sum = 0.0;
  for (unsigned y = 0; y < size; y++) {
    for (unsigned x = 0; x < size; x++) {
      KdsRay ray, shadow;
      KdsHit hit;
      uint8_t blocked = 0;
      kds_view_primary_ray(&view, x, y, &ray);
      if ((st = kds_intersect1(tree, &ray, &hit)) != KDS_OK) return fail("intersect", st);
      unsigned char *px = rgb + 3 * ((size_t)y * size + x);
      if (hit.geom_id == KDS_INVALID_ID) {
        px[0] = 40, px[1] = 44, px[2] = 52;
        continue;
      }
      hits++;
      t_sum += hit.t;
      kds_view_shadow_ray(&view, &ray, &hit, &shadow);
      if ((st = kds_occluded1_from(tree, &shadow, hit.start_leaf, &blocked)) != KDS_OK) return fail("occluded", st);
      shadowed += blocked;
      /* Lambert on the normal turned toward the eye, a dim ambient term in shadow. */
      float n[3] = {hit.ng[0], hit.ng[1], hit.ng[2]};
      if (n[0] * ray.dir[0] + n[1] * ray.dir[1] + n[2] * ray.dir[2] > 0) n[0] = -n[0], n[1] = -n[1], n[2] = -n[2];
      float c = n[0] * shadow.dir[0] + n[1] * shadow.dir[1] + n[2] * shadow.dir[2];
      float shade = 0.12f + (blocked ? 0.0f : 0.88f * (c > 0 ? c : 0));
      px[0] = (unsigned char)(255 * shade * 0.95f), px[1] = (unsigned char)(255 * shade * 0.85f);
      px[2] = (unsigned char)(255 * shade * 0.70f);
    }
  }
  printf("rays=%zu hits=%zu shadowed=%zu t_sum=%.17g\n", (size_t)size * size, hits, shadowed, t_sum);
  fprintf(stderr, "render: %s: %llu triangles, %llu nodes, built in %.3f s; %ux%u, %zu hits\n", mesh,
          (unsigned long long)stats.triangles, (unsigned long long)stats.nodes, stats.build_seconds, size, size, hits);
  int bad = out ? write_ppm(out, rgb, size, size) : 0;
  free(rgb);
  kds_tree_release(tree);
  return bad;
}
