// Animation files (`treeray animate`, README "Animation files"): keyframed
// poses of named objects and a camera path, turned into one edit file per
// frame (common/scene_edits.h) that takes the scene from the frame before
// to this one, so that a cluster renders each frame after its edits with
// no placement.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace treeray {

struct Animation {
  struct Pose {
    int frame = 0;
    std::array<double, 3> translate{0, 0, 0};
    std::array<double, 3> rotate_deg{0, 0, 0};  // about x, then y, then z
  };
  struct Track {
    std::array<double, 3> pivot{0, 0, 0};  // what rotations turn about
    std::vector<Pose> keys;                // ascending frames
  };
  struct CameraKey {
    int frame = 0;
    std::map<std::string, std::vector<double>> values;  // position, look_at, up, vfov_deg
  };
  int frames = 0;
  std::map<std::string, Track> objects;  // by object name
  std::vector<CameraKey> camera;         // ascending frames; empty = the scene's camera
};

// Parses an animation file; errors name the JSON path.
absl::StatusOr<Animation> ParseAnimation(const std::string& json_text);

// The edit file that takes the scene from frame `frame - 1` (for frame 0:
// the scene as loaded, every pose the identity) to `frame`. `camera_json`
// is the scene's camera object: the camera path's keys replace its
// position, look_at, up and vfov_deg. An empty "edits" list when nothing
// moves.
std::string FrameEdits(const Animation& animation, int frame, const std::string& camera_json);

}  // namespace treeray
