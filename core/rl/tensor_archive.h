#pragma once
// The weights archive of model format 3 (internal to core/rl): named tensors in a flat,
// fully validated binary table, so that reading a model never runs libtorch's TorchScript
// archive parser (which crashes on some corrupt archives of formats 1 and 2).
//
// Layout (little-endian): count u32, then per tensor: name length u16, name, dtype u8
// (0 float32, 1 int64, 2 uint8, 3 float64), rank u8, dims i64[rank], the raw elements.

#include <torch/torch.h>

#include <map>
#include <string>

namespace teesim::rl {

class TensorArchive {
public:
    void put(const std::string& name, const torch::Tensor& t);
    bool has(const std::string& name) const { return m_tensors.count(name) != 0; }
    // Throws teesim::Error naming `path` when the tensor is missing.
    const torch::Tensor& get(const std::string& name, const std::string& path) const;
    const std::map<std::string, torch::Tensor>& tensors() const { return m_tensors; }

    std::string encode() const;
    // Throws teesim::Error naming `path` for a truncated or malformed table, a duplicate
    // name, or bytes after the last tensor.
    static TensorArchive decode(const std::string& bytes, const std::string& path);

private:
    std::map<std::string, torch::Tensor> m_tensors;
};

} // namespace teesim::rl
