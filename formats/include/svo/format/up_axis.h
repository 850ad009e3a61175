// svo/format/up_axis.h
// Brief: the up axis of an object (which world direction is "up"), the names it has on command
// lines and in a .svo file's metadata (FORMAT.md, "Metadata": key "up_axis"), and the lookup of
// that key. Standard library only.
#pragma once

#include <string_view>

namespace svo::format {

// A signed world axis. Files without a recorded up axis are +y (the glTF and OpenGL convention,
// and what every .svo written before the key existed was rendered with).
enum class UpAxis { PosX, NegX, PosY, NegY, PosZ, NegZ };

// "+x" "-x" "+y" "-y" "+z" "-z".
const char* upAxisName(UpAxis a);
// Parses exactly one of the six names; false (and *out untouched) for anything else.
bool parseUpAxis(std::string_view s, UpAxis* out);
// The names as one string for messages and help: "+x, -x, +y, -y, +z or -z".
const char* upAxisNames();

// The "up_axis" member of the metadata's top-level JSON object: true and *out set when the
// metadata is a JSON object with a top-level "up_axis" string holding one of the six names;
// false (and *out untouched) when the key is absent, not a string, not one of the names, or the
// text is not a JSON object. Keys nested in inner objects are not looked at.
bool metadataUpAxis(std::string_view metadataJson, UpAxis* out);

}  // namespace svo::format
