// Seeded scenes and edit files for the live-edit tests: a scene of
// spheres, boxes, triangles and a small mesh, and a stream of random edit
// files over it (moves of every kind, removals, inserts, lights and, when
// asked, the camera), each also applied to the whole scene file by
// ApplyEdits: the reference a cluster's tree must render bit for bit.
#pragma once

#include <cstdint>
#include <map>
#include <random>
#include <string>

namespace treeray::testing {

class EditSequence {
 public:
  // `spheres` named s0..; mesh objects name `mesh_file`, by default the
  // project's Cornell box by its absolute path (a scene sent to a
  // coordinator names it relative to its own folder instead).
  EditSequence(uint32_t seed, int spheres, bool camera_ops, std::string mesh_file = "");
  // The whole scene file after every edit file so far.
  const std::string& scene_json() const { return scene_; }
  // The next edit file (up to `max_ops` operations), applied to scene_json().
  std::string Next(int max_ops);
  int operations() const { return operations_; }

 private:
  std::string RandomObject(const std::string& name, std::string* type);
  std::mt19937 rng_;
  bool camera_ops_;
  std::string mesh_file_;
  std::string scene_;
  std::map<std::string, std::string> live_;  // name -> type
  int next_name_ = 0;
  int operations_ = 0;
};

}  // namespace treeray::testing
