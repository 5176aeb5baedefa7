// Output files checked before the work that makes them, and kept when they still cannot be written at
// the end (issue 25: a missing folder cost a whole render). A render's outputs are checked before it
// loads anything; a write that fails after the work goes to a fallback file, and the message says where.
#pragma once
#include <cstdint>
#include <functional>
#include <string>

namespace envgrid {

// Creates the folder of `path` when it is missing (as Blender does), and refuses, with a message naming
// the path, the reason and the errno text, a path that is a folder, a folder that cannot be created or
// written, or one with less free space than `bytes`.
void prepare_output_path(const std::string& path, uint64_t bytes, const std::string& what = "output");

// Refuses a file name without `extension` (".exr", ".png"; any case): the image writer picks the format
// by it, so a name without it fails only once the image is made.
void check_output_extension(const std::string& path, const std::string& extension, const std::string& what = "output");

// An EXR's size at most: width x height x (4 colour + 2 noise channels) x 4 bytes, plus its headers.
uint64_t exr_size_bound(int width, int height);

// Where an output that cannot be written at `path` is kept: envgrid-unsaved-<its file name> in the
// current folder, or else in the temporary folder.
std::string unsaved_output_path(const std::string& path, int attempt);

// write(path); when it throws, write(fallback) at unsaved_output_path's places, then throws the first
// error with where the output is kept ("... ; kept at FALLBACK"), or with each place's error when none
// could be written.
void write_or_keep(const std::string& path, const std::function<void(const std::string&)>& write);

}  // namespace envgrid
