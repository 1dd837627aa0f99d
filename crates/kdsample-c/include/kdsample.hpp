// kdsample.hpp: a header-only C++17 wrapper of the C API (kdsample.h). RAII owners of scenes and trees,
// errors as exceptions (kds::Error, with the status and kdsample's sentence), the C structs as they are.
//
//   kds::Scene scene;
//   scene.add_file("bunny.ply");
//   kds::Tree tree = scene.build();            // or scene.build(options)
//   KdsHit hit = tree.intersect(ray);          // hit.geom_id == KDS_INVALID_ID: a miss
//   std::vector<KdsHit> hits = tree.intersect(rays);
//
// A kds::Tree is immutable: query it from any number of threads at once.
#ifndef KDSAMPLE_HPP
#define KDSAMPLE_HPP

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "kdsample.h"

namespace kds {

/// A failed call: its status and the sentence kds_last_error() gave.
class Error : public std::runtime_error {
 public:
  Error(KdsStatus status, const std::string& message) : std::runtime_error(message), status_(status) {}
  KdsStatus status() const noexcept { return status_; }

 private:
  KdsStatus status_;
};

/// Throws kds::Error unless `status` is KDS_OK.
inline void check(KdsStatus status) {
  if (status != KDS_OK) {
    throw Error(status, std::string(kds_status_name(status)) + ": " + kds_last_error());
  }
}

/// The defaults of kds_build_options_init (the fast preset, the full build, all cores).
inline KdsBuildOptions default_options() {
  KdsBuildOptions o;
  check(kds_build_options_init(&o));
  return o;
}

/// A built tree (owning).
class Tree {
 public:
  /// Takes ownership of a tree from the C API.
  explicit Tree(KdsTree* tree) : tree_(tree, &kds_tree_release) {}

  /// Loads a tree saved by save() (or by kdsample's Python module or command line).
  static Tree load(const std::string& path) {
    KdsTree* t = nullptr;
    check(kds_tree_load(path.c_str(), &t));
    return Tree(t);
  }

  void save(const std::string& path) const { check(kds_tree_save(get(), path.c_str())); }

  KdsTreeStats stats() const {
    KdsTreeStats s;
    check(kds_tree_stats(get(), &s));
    return s;
  }

  KdsHit intersect(const KdsRay& ray) const {
    KdsHit h;
    check(kds_intersect1(get(), &ray, &h));
    return h;
  }

  bool occluded(const KdsRay& ray, uint32_t start_leaf = KDS_INVALID_ID) const {
    uint8_t o = 0;
    check(kds_occluded1_from(get(), &ray, start_leaf, &o));
    return o != 0;
  }

  /// Closest hits of a batch, on `threads` threads (0: all cores).
  std::vector<KdsHit> intersect(const std::vector<KdsRay>& rays, uint32_t flags = KDS_BATCH_DEFAULT,
                                uint32_t threads = 0) const {
    std::vector<KdsHit> hits(rays.size());
    check(kds_intersect(get(), rays.data(), rays.size(), hits.data(), flags, threads));
    return hits;
  }

  /// Occlusion of a batch, ray i started in start_leaves[i] (empty: every ray from the root).
  std::vector<uint8_t> occluded(const std::vector<KdsRay>& rays, const std::vector<uint32_t>& start_leaves,
                                uint32_t threads = 0) const {
    if (!start_leaves.empty() && start_leaves.size() != rays.size()) {
      throw Error(KDS_ERROR_INVALID_ARGUMENT, "start_leaves: one per ray, or none");
    }
    std::vector<uint8_t> out(rays.size());
    const uint32_t* starts = start_leaves.empty() ? nullptr : start_leaves.data();
    check(kds_occluded_from(get(), rays.data(), starts, rays.size(), out.data(), threads));
    return out;
  }

  /// The standard view of the tree's box (KDS_UP_*), width x height pixels.
  KdsView standard_view(uint32_t width, uint32_t height, uint32_t up = KDS_UP_Y) const {
    KdsView v;
    check(kds_standard_view(get(), up, width, height, &v));
    return v;
  }

  const KdsTree* get() const noexcept { return tree_.get(); }

 private:
  std::unique_ptr<KdsTree, void (*)(KdsTree*)> tree_;
};

/// Geometry to build trees over (owning).
class Scene {
 public:
  Scene() : scene_(nullptr, &kds_scene_release) {
    KdsScene* s = nullptr;
    check(kds_scene_new(&s));
    scene_.reset(s);
  }

  /// Adds a mesh of packed xyz floats and uint32 index triples; returns its geometry id.
  uint32_t add_triangles(const std::vector<float>& xyz, const std::vector<uint32_t>& indices) {
    uint32_t id = 0;
    check(kds_scene_add_triangles(scene_.get(), xyz.data(), xyz.size() / 3, 0, indices.data(), indices.size() / 3, 0,
                                  &id));
    return id;
  }

  /// Adds a mesh file (or builtin:NAME); returns its geometry id.
  uint32_t add_file(const std::string& path) {
    uint32_t id = 0;
    check(kds_scene_add_file(scene_.get(), path.c_str(), &id));
    return id;
  }

  Tree build(const KdsBuildOptions& options = default_options()) const {
    KdsTree* t = nullptr;
    check(kds_scene_build(scene_.get(), &options, &t));
    return Tree(t);
  }

 private:
  std::unique_ptr<KdsScene, void (*)(KdsScene*)> scene_;
};

/// The primary ray through pixel (x, y) of `view`.
inline KdsRay primary_ray(const KdsView& view, uint32_t x, uint32_t y) {
  KdsRay r;
  check(kds_view_primary_ray(&view, x, y, &r));
  return r;
}

/// The shadow ray of `hit` on `primary` toward the view's light.
inline KdsRay shadow_ray(const KdsView& view, const KdsRay& primary, const KdsHit& hit) {
  KdsRay r;
  check(kds_view_shadow_ray(&view, &primary, &hit, &r));
  return r;
}

}  // namespace kds

#endif  // KDSAMPLE_HPP
