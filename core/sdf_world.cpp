#include "core/sdf_world.hpp"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sdf/Box.hh>
#include <sdf/Collision.hh>
#include <sdf/Console.hh>
#include <sdf/Cylinder.hh>
#include <sdf/Geometry.hh>
#include <sdf/Link.hh>
#include <sdf/Model.hh>
#include <sdf/ParserConfig.hh>
#include <sdf/Root.hh>
#include <sdf/Sphere.hh>
#include <sdf/World.hh>
#include <sstream>

#include "core/map_file.hpp"

namespace batchnav {

namespace {

namespace fs = std::filesystem;

std::vector<std::string> split_path(const char* v) {
  std::vector<std::string> out;
  if (!v) return out;
  std::stringstream ss(v);
  for (std::string part; std::getline(ss, part, ':');)
    if (!part.empty()) out.push_back(part);
  return out;
}

std::string errors_text(const sdf::Errors& errors) {
  std::string s;
  for (size_t k = 0; k < errors.size() && k < 5; ++k) s += (k ? "; " : "") + errors[k].Message();
  if (errors.size() > 5) s += "; and " + std::to_string(errors.size() - 5) + " more";
  return s;
}

const char* geometry_name(sdf::GeometryType t) {
  switch (t) {
    case sdf::GeometryType::EMPTY:
      return "empty";
    case sdf::GeometryType::BOX:
      return "box";
    case sdf::GeometryType::CYLINDER:
      return "cylinder";
    case sdf::GeometryType::PLANE:
      return "plane";
    case sdf::GeometryType::SPHERE:
      return "sphere";
    case sdf::GeometryType::MESH:
      return "mesh";
    case sdf::GeometryType::HEIGHTMAP:
      return "heightmap";
    case sdf::GeometryType::CAPSULE:
      return "capsule";
    case sdf::GeometryType::ELLIPSOID:
      return "ellipsoid";
    default:
      return "other";
  }
}

// Adds the collisions of `model` (posed at X_WM) and of its nested models.
void add_model(const sdf::Model& model, const ignition::math::Pose3d& X_WM, float plane_z,
               const std::string& prefix, SdfGeometry& out) {
  ++out.models;
  const std::string mname = prefix + model.Name();
  if (!model.Static())
    out.notes.push_back(mname + ": not static; its collisions are taken at their initial poses");
  for (uint64_t l = 0; l < model.LinkCount(); ++l) {
    const sdf::Link* link = model.LinkByIndex(l);
    for (uint64_t c = 0; c < link->CollisionCount(); ++c) {
      const sdf::Collision* col = link->CollisionByIndex(c);
      ++out.collisions;
      const std::string where = mname + "/" + link->Name() + "/" + col->Name();
      ignition::math::Pose3d X_MC;
      col->SemanticPose().Resolve(X_MC, "__model__");
      const ignition::math::Pose3d X = X_WM * X_MC;
      const sdf::Geometry* g = col->Geom();
      const sdf::GeometryType type = g->Type();
      const double roll = X.Rot().Roll(), pitch = X.Rot().Pitch(), yaw = X.Rot().Yaw();
      const bool upright = std::fabs(roll) < 1e-6 && std::fabs(pitch) < 1e-6;
      const double z = X.Pos().Z();
      auto out_of_plane = [&](double half_height) {
        if (std::fabs(plane_z - z) <= half_height) return false;
        out.notes.push_back(where + ": " + geometry_name(type) + " does not reach the scan plane");
        return true;
      };
      if (type == sdf::GeometryType::PLANE) {
        out.notes.push_back(where + ": plane (a floor) left out");
      } else if (type == sdf::GeometryType::BOX && upright) {
        const auto size = g->BoxShape()->Size();
        if (out_of_plane(0.5 * size.Z())) continue;
        out.boxes.push_back({float(X.Pos().X()), float(X.Pos().Y()), float(0.5 * size.X()),
                             float(0.5 * size.Y()), float(yaw)});
      } else if (type == sdf::GeometryType::CYLINDER && upright) {
        if (out_of_plane(0.5 * g->CylinderShape()->Length())) continue;
        out.circles.push_back(
            {float(X.Pos().X()), float(X.Pos().Y()), float(g->CylinderShape()->Radius())});
      } else if (type == sdf::GeometryType::SPHERE) {
        const double r = g->SphereShape()->Radius(), dz = plane_z - z;
        if (out_of_plane(r) || r * r - dz * dz <= 0.0) continue;
        out.circles.push_back(
            {float(X.Pos().X()), float(X.Pos().Y()), float(std::sqrt(r * r - dz * dz))});
      } else {
        out.skipped.push_back(where + ": " + geometry_name(type) + (upright ? "" : " (tilted)") +
                              " geometry is not supported");
      }
    }
  }
  for (uint64_t m = 0; m < model.ModelCount(); ++m) {
    const sdf::Model* nested = model.ModelByIndex(m);
    ignition::math::Pose3d X_MN = nested->RawPose();
    nested->SemanticPose().Resolve(X_MN, "__model__");
    add_model(*nested, X_WM * X_MN, plane_z, mname + "::", out);
  }
}

}  // namespace

SdfGeometry load_sdf_world(const std::string& path, const std::vector<std::string>& model_path,
                           float plane_z) {
  if (!fs::is_regular_file(path)) throw MapFileError(path + ": cannot open the SDF world file");
  std::vector<std::string> dirs = model_path;
  for (const char* var : {"GAZEBO_MODEL_PATH", "SDF_PATH"})
    for (const auto& d : split_path(std::getenv(var))) dirs.push_back(d);
  const fs::path here = fs::path(path).parent_path();  // then the world's folder and its models/
  dirs.push_back(here.string());
  dirs.push_back((here / "models").string());
  sdf::ParserConfig config;
  config.SetFindCallback([dirs](const std::string& uri) -> std::string {
    std::string name = uri;
    for (const char* scheme : {"model://", "file://"})
      if (name.rfind(scheme, 0) == 0) name = name.substr(std::string(scheme).size());
    if (fs::path(name).is_absolute() && fs::exists(name)) return name;
    for (const auto& d : dirs)
      if (fs::exists(fs::path(d) / name)) return (fs::path(d) / name).string();
    return "";
  });
  sdf::Console::Instance()->SetQuiet(true);  // its errors come back in the exception
  sdf::Root root;
  const sdf::Errors errors = root.Load(path, config);
  if (!errors.empty()) throw MapFileError(path + ": " + errors_text(errors));
  if (root.WorldCount() == 0) throw MapFileError(path + ": no <world> in the SDF file");
  const sdf::World* world = root.WorldByIndex(0);
  SdfGeometry out;
  for (uint64_t m = 0; m < world->ModelCount(); ++m) {
    const sdf::Model* model = world->ModelByIndex(m);
    ignition::math::Pose3d X_WM = model->RawPose();
    const sdf::Errors e = model->SemanticPose().Resolve(X_WM, "world");
    if (!e.empty()) throw MapFileError(path + ": model " + model->Name() + ": " + errors_text(e));
    add_model(*model, X_WM, plane_z, "", out);
  }
  if (out.boxes.empty() && out.circles.empty())
    throw MapFileError(path + ": no box, cylinder or sphere collision crosses the scan plane z = " +
                       std::to_string(plane_z) + " m");
  return out;
}

}  // namespace batchnav
