// render.cpp: render.c's job in C++17 through kdsample.hpp (RAII, exceptions), with the batch calls:
// all primary rays in one kds_intersect, all shadow rays in one kds_occluded_from (each from its hit's
// leaf). Prints the same line as render.c, so the two (and the Rust library) can be compared:
//   rays=N hits=H shadowed=S t_sum=T
//
//   c++ -std=c++17 -O2 render.cpp $(pkg-config --cflags --libs kdsample) -o render_cpp
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "kdsample.hpp"

int main(int argc, char** argv) try {
  if (argc < 2) {
    std::fprintf(stderr, "usage: render_cpp MESH [SIZE [PERCENT]]\n");
    return 2;
  }
  const unsigned size = argc > 2 ? static_cast<unsigned>(std::strtoul(argv[2], nullptr, 10)) : 256;
  KdsBuildOptions options = kds::default_options();
  if (argc > 3) options.sample_percent = std::strtod(argv[3], nullptr);

  kds::Scene scene;
  scene.add_file(argv[1]);
  const kds::Tree tree = scene.build(options);
  const KdsView view = tree.standard_view(size, size);

  std::vector<KdsRay> primary;
  primary.reserve(static_cast<size_t>(size) * size);
  for (unsigned y = 0; y < size; y++)
    for (unsigned x = 0; x < size; x++) primary.push_back(kds::primary_ray(view, x, y));
  const std::vector<KdsHit> hits = tree.intersect(primary);

  std::vector<KdsRay> shadows;
  std::vector<uint32_t> starts;
  double t_sum = 0.0;
  for (size_t i = 0; i < hits.size(); i++) {
    if (hits[i].geom_id == KDS_INVALID_ID) continue;
    t_sum += hits[i].t;
    shadows.push_back(kds::shadow_ray(view, primary[i], hits[i]));
    starts.push_back(hits[i].start_leaf);
  }
  const std::vector<uint8_t> blocked = tree.occluded(shadows, starts);
  size_t shadowed = 0;
  for (uint8_t b : blocked) shadowed += b;
  std::printf("rays=%zu hits=%zu shadowed=%zu t_sum=%.17g\n", primary.size(), shadows.size(), shadowed, t_sum);

  // Errors are exceptions with kdsample's sentence.
  try {
    kds::Scene().build();
  } catch (const kds::Error& e) {
    std::fprintf(stderr, "render_cpp: an empty scene is refused as expected: %s\n", e.what());
  }
  return 0;
} catch (const kds::Error& e) {
  std::fprintf(stderr, "render_cpp: %s\n", e.what());
  return 1;
}
