// Gazebo worlds: an SDF `.world` (or `.sdf`) file read with libsdformat, the parser Gazebo
// itself uses, into the plane's colliders. Every model's links' collision geometry is posed in
// the world frame (model, link and collision poses composed; included models resolved by URI
// from a search path) and cut by the scan plane z = plane_z:
//  - a box standing upright (no roll or pitch) becomes a box collider with its yaw;
//  - an upright cylinder a circle collider of its radius;
//  - a sphere the circle it cuts from the plane;
//  - geometry that does not reach the plane (a ground plane, a shelf above the sensor) is left
//    out, as the LiDAR would not see it;
//  - anything else (meshes, tilted boxes and cylinders, capsules, heightmaps, ...) is listed in
//    `skipped`, never dropped silently.
// Non-static models are taken at their initial poses (listed in `notes`).
#pragma once

#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace batchnav {

struct SdfGeometry {
  std::vector<Box> boxes;
  std::vector<Circle> circles;
  int models = 0, collisions = 0;
  std::vector<std::string> skipped;  // "model/link/collision: why", one per collision left out
  std::vector<std::string> notes;    // informational: out-of-plane geometry, non-static models
};

// Throws MapFileError (core/map_file.hpp) naming the file and libsdformat's errors. `model_path`
// lists folders that `model://NAME` URIs are looked up in (NAME/ inside one of them), before
// GAZEBO_MODEL_PATH, SDF_PATH, the world file's folder and its models/ subfolder.
SdfGeometry load_sdf_world(const std::string& path, const std::vector<std::string>& model_path,
                           float plane_z);

}  // namespace batchnav
