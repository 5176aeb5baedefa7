// The glTF loader's accessors and buffer views: every index and byte range checked before it is read.
#include <algorithm>
#include <cstring>

#include "common/scene/gltf_internal.h"

namespace envgrid::gltf {
namespace {

template <class F>
void for_each_element(const ElementRange& range, F&& f) {
  for (size_t i = 0; i < range.count; ++i) f(i, range.base + i * range.stride);
}

float component_as_float(const tinygltf::Accessor& acc, const unsigned char* src, int c) {
  switch (acc.componentType) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT: {
      float v;
      std::memcpy(&v, src + 4 * c, 4);
      return v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return acc.normalized ? src[c] / 255.0f : float(src[c]);
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      int8_t v;
      std::memcpy(&v, src + c, 1);
      return acc.normalized ? std::max(v / 127.0f, -1.0f) : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
      uint16_t v;
      std::memcpy(&v, src + 2 * c, 2);
      return acc.normalized ? v / 65535.0f : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      int16_t v;
      std::memcpy(&v, src + 2 * c, 2);
      return acc.normalized ? std::max(v / 32767.0f, -1.0f) : float(v);
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
      uint32_t v;
      std::memcpy(&v, src + 4 * c, 4);
      return float(v);
    }
    default: return 0;
  }
}

}  // namespace

// glTF indices are >= 0 and tinygltf reads an absent one as -1; any other value outside the file's
// `count` objects is refused, named by its path in the file. True when the index is present.
bool Loader::present_index(int value, size_t count, const std::string& json_path, const char* kind) const {
  if (value == -1) return false;
  if (value < 0 || size_t(value) >= count)
    fail(json_path + " = " + std::to_string(value) + " is not one of the file's " + std::to_string(count) + " " + kind);
  return true;
}

const tinygltf::Accessor& Loader::accessor(int index, const std::string& what) const {
  if (index < 0 || index >= int(model_.accessors.size()))
    fail(what + ": accessor " + std::to_string(index) + " does not exist");
  return model_.accessors[index];
}

// Checks that the accessor's elements lie inside its buffer view and buffer, before anything is
// allocated for them (a header may claim any count).
ElementRange Loader::elements(const tinygltf::Accessor& acc, int index, const std::string& what) const {
  const std::string acc_path = "accessors[" + std::to_string(index) + "]";
  if (acc.componentType < TINYGLTF_COMPONENT_TYPE_BYTE || acc.componentType > TINYGLTF_COMPONENT_TYPE_FLOAT ||
      acc.componentType == TINYGLTF_COMPONENT_TYPE_INT)
    fail(acc_path + ".componentType = " + std::to_string(acc.componentType) + " is not a glTF component type");
  if (acc.count == 0) return {};
  if (acc.bufferView < -1)
    present_index(acc.bufferView, model_.bufferViews.size(), acc_path + ".bufferView", "bufferViews");
  if (acc.bufferView < 0) fail(what + ": accessor " + std::to_string(index) + " has no bufferView");
  if (acc.bufferView >= int(model_.bufferViews.size()))
    fail(what + ": accessor " + std::to_string(index) + " names bufferView " + std::to_string(acc.bufferView) +
         " which does not exist");
  const auto& view = model_.bufferViews[acc.bufferView];
  const int comp_size = tinygltf::GetComponentSizeInBytes(acc.componentType);
  const int ncomp = tinygltf::GetNumComponentsInType(acc.type);
  if (comp_size <= 0 || ncomp <= 0) fail(what + ": accessor " + std::to_string(index) + " has an invalid type");
  const size_t elem_size = size_t(comp_size) * ncomp;
  const size_t stride = view.byteStride ? view.byteStride : elem_size;
  const unsigned char* base = acc.count < (size_t(1) << 32)
                                  ? view_range(acc.bufferView, acc.byteOffset, (acc.count - 1) * stride + elem_size)
                                  : nullptr;
  if (!base)
    fail(what + ": accessor " + std::to_string(index) + " (" + std::to_string(acc.count) +
         " elements) reads past the end of bufferView " + std::to_string(acc.bufferView) + " / buffer " +
         std::to_string(view.buffer) + " (" + std::to_string(model_.buffers[view.buffer].data.size()) + " bytes)");
  return {base, stride, acc.count};
}

// Bytes [offset, offset + bytes) of buffer view `view_index` (an index the caller checked), or nullptr
// when they, or the view itself, run past the end; a view whose buffer is not one of the file's is
// refused, named.
const unsigned char* Loader::view_range(int view_index, size_t offset, size_t bytes) const {
  const auto& view = model_.bufferViews[size_t(view_index)];
  if (view.buffer < 0 || view.buffer >= int(model_.buffers.size()))
    fail("bufferViews[" + std::to_string(view_index) + "].buffer = " + std::to_string(view.buffer) +
         " is not one of the file's " + std::to_string(model_.buffers.size()) + " buffers");
  const auto& data = model_.buffers[size_t(view.buffer)].data;
  const bool fits = view.byteOffset <= data.size() && view.byteLength <= data.size() - view.byteOffset &&
                    offset <= view.byteLength && bytes <= view.byteLength - offset;
  return fits ? data.data() + view.byteOffset + offset : nullptr;
}

// Reads an accessor as `components` floats per element (normalised integers are converted).
std::vector<float> Loader::read_floats(int accessor_index, int components, const std::string& what) const {
  const auto& acc = accessor(accessor_index, what);
  if (tinygltf::GetNumComponentsInType(acc.type) != components)
    fail(what + ": accessor " + std::to_string(accessor_index) + " has " +
         std::to_string(tinygltf::GetNumComponentsInType(acc.type)) + " components, expected " +
         std::to_string(components));
  // A sparse accessor without a bufferView starts from zeros (the spec's rule), then takes its
  // substituted elements.
  std::vector<float> out;
  if (acc.sparse.isSparse && acc.bufferView < 0) {
    if (acc.count >= (size_t(1) << 32)) fail(what + ": accessor " + std::to_string(accessor_index) + " is too large");
    out.assign(acc.count * components, 0.0f);
  } else {
    const ElementRange range = elements(acc, accessor_index, what);
    out.resize(range.count * components);
    for_each_element(range, [&](size_t i, const unsigned char* src) {
      for (int c = 0; c < components; ++c) out[i * components + c] = component_as_float(acc, src, c);
    });
  }
  if (acc.sparse.isSparse) apply_sparse(acc, accessor_index, components, out);
  return out;
}

// The substitutions of a sparse accessor (indices strictly increasing and inside the accessor, both
// arrays inside their buffer views), written over `out`.
void Loader::apply_sparse(const tinygltf::Accessor& acc, int accessor_index, int components,
                          std::vector<float>& out) const {
  const std::string path = "accessors[" + std::to_string(accessor_index) + "].sparse";
  const auto& sp = acc.sparse;
  if (sp.count <= 0 || size_t(sp.count) > acc.count)
    fail(path + ".count = " + std::to_string(sp.count) + " is not in [1, " + std::to_string(acc.count) + "]");
  auto view_bytes = [&](int view_index, int byte_offset, size_t bytes, const std::string& field) {
    if (view_index < 0 || view_index >= int(model_.bufferViews.size()))
      fail(path + "." + field + ".bufferView = " + std::to_string(view_index) + " is not one of the file's " +
           std::to_string(model_.bufferViews.size()) + " bufferViews");
    const unsigned char* at = byte_offset < 0 ? nullptr : view_range(view_index, size_t(byte_offset), bytes);
    if (!at) fail(path + "." + field + " reads past the end of bufferView " + std::to_string(view_index));
    return at;
  };
  const int index_size = tinygltf::GetComponentSizeInBytes(sp.indices.componentType);
  if (sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE &&
      sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
      sp.indices.componentType != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
    fail(path + ".indices.componentType = " + std::to_string(sp.indices.componentType) +
         " is not an unsigned integer type");
  const size_t elem_size = size_t(tinygltf::GetComponentSizeInBytes(acc.componentType)) * components;
  const unsigned char* indices =
      view_bytes(sp.indices.bufferView, sp.indices.byteOffset, size_t(sp.count) * index_size, "indices");
  const unsigned char* values =
      view_bytes(sp.values.bufferView, sp.values.byteOffset, size_t(sp.count) * elem_size, "values");
  int64_t previous = -1;
  for (int k = 0; k < sp.count; ++k) {
    uint32_t i = 0;
    if (index_size == 1) i = indices[k];
    else if (index_size == 2) {
      uint16_t v;
      std::memcpy(&v, indices + 2 * k, 2);
      i = v;
    } else std::memcpy(&i, indices + 4 * size_t(k), 4);
    if (int64_t(i) <= previous || i >= acc.count)
      fail(path + ".indices[" + std::to_string(k) + "] = " + std::to_string(i) +
           " is not increasing inside the accessor's " + std::to_string(acc.count) + " elements");
    previous = i;
    for (int c = 0; c < components; ++c)
      out[size_t(i) * components + c] = component_as_float(acc, values + k * elem_size, c);
  }
}

std::vector<uint32_t> Loader::read_indices(int accessor_index, const std::string& what) const {
  const auto& acc = accessor(accessor_index, what);
  if (acc.sparse.isSparse)
    fail(what + ": accessor " + std::to_string(accessor_index) + " is sparse (indices may not be)");
  if (acc.type != TINYGLTF_TYPE_SCALAR) fail(what + ": index accessor is not SCALAR");
  const ElementRange range = elements(acc, accessor_index, what);
  std::vector<uint32_t> out(range.count);
  for_each_element(range, [&](size_t i, const unsigned char* src) {
    switch (acc.componentType) {
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: out[i] = *src; break;
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        uint16_t v;
        std::memcpy(&v, src, 2);
        out[i] = v;
        break;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        uint32_t v;
        std::memcpy(&v, src, 4);
        out[i] = v;
        break;
      }
      default:
        fail(what + ": index component type " + std::to_string(acc.componentType) + " is not an unsigned integer");
    }
  });
  return out;
}

}  // namespace envgrid::gltf
