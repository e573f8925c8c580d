// ROS map_server map files: a YAML file (image, resolution, origin, negate, occupied_thresh,
// free_thresh, mode) that names a PGM or PNG image, read into an OccupancyGrid exactly as
// map_server reads them, and written back as YAML + PGM that map_server, nav2 and RViz open.
//
// Reading (map_server's rules): a pixel's colour x (0-255; a colour image's channels averaged)
// gives p = (255 - x) / 255, or x / 255 with negate. trinary (the default): p > occupied_thresh
// is 100, p < free_thresh is 0, anything else -1. scale: the same, but values in between map
// linearly onto 0-99, and a pixel that is not fully opaque is -1. raw: the value is x itself,
// and x > 100 is -1. The image's top row is the grid's top row (row height - 1).
#pragma once

#include <stdexcept>
#include <string>

#include "core/occupancy.hpp"

namespace batchnav {

// A bad map file: the message names the file (and the key or the line where there is one).
class MapFileError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The largest grid a map file may describe (per side, and in all).
inline constexpr int kMaxMapSide = 32768;
inline constexpr long long kMaxMapCells = 1LL << 28;

// Reads a map_server YAML file and its image. Throws MapFileError.
OccupancyGrid load_map_yaml(const std::string& yaml_path);

// Reads a PGM (P5 binary or P2 text, maxval up to 65535, scaled to 0-255) or PNG image as 8-bit
// gray values, top row first; `alpha` gets 255 where a pixel is opaque (PGM: everywhere).
// Throws MapFileError.
void read_gray_image(const std::string& path, int& width, int& height, std::vector<uint8_t>& gray,
                     std::vector<uint8_t>& alpha);

// Writes `yaml_path` and, beside it, the image `<stem>.pgm` (trinary: 0 occupied, 254 free,
// 205 unknown, as map_saver writes them), both atomically. Returns the image's path.
std::string save_map_yaml(const OccupancyGrid& g, const std::string& yaml_path);

}  // namespace batchnav
