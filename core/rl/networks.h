#pragma once
// Networks of the CRL agent (internal to core/rl: includes libtorch).

#include "rl/agent_config.h"

#include <torch/torch.h>

namespace teesim::rl {

// Image encoder: [N, 1, S, S] in [0, 1] -> [N, featureDim].
//  "cnn" (CPU default): a patch-merging CNN of convolutions whose stride equals their kernel
//     (4x4/4, then 2x2/2 twice), computed as GEMMs on non-overlapping patches in NHWC. Forward
//     and backward are plain matrix products, which libtorch runs fast on a CPU; overlapping
//     3x3 convolutions pay a slow input-gradient path there (docs/ARCHITECTURE.md §5).
//  "conv3x3": four 3x3 stride-2 convolutions (channels_last), the classic small encoder.
//  "resnet18": ResNet-18 with a one-channel stem, for GPUs.
struct EncoderImpl : torch::nn::Module {
    explicit EncoderImpl(const AgentConfig& c);
    torch::Tensor forward(torch::Tensor x);
    // "cnn" only: the same network on its first layer's input as produced by cnnPatchRows,
    // [N * (S/4)^2, 16] rows in hierarchical patch order. Every later patch merge is then a
    // free view (no permute copies forward or backward).
    torch::Tensor forwardPatchRows(const torch::Tensor& rows);
    // The previous implementation of forward (permute copies between the stages), kept to
    // show that the fast path computes the same function and gradients.
    torch::Tensor forwardReference(torch::Tensor x);
    std::string kind;
    std::vector<torch::nn::Linear> patchLayers;  // "cnn": one per stage
    std::vector<int64_t> patchSizes;
    torch::nn::Sequential body{nullptr};
    torch::nn::Linear head{nullptr};
    torch::nn::LayerNorm norm{nullptr};
};
TORCH_MODULE(Encoder);

// The "cnn" encoder's first-layer input for n uint8 images [n, side, side]: each image shifted
// by (dy[i] - pad, dx[i] - pad) pixels with edge replication (dy, dx in [0, 2 pad]; null: no
// shift), scaled to [0, 1], and cut into 4x4 patches whose rows are ordered hierarchically,
// (image, Y3, X3, y2, x2, y1, x1) with Y = (Y3 * 2 + y2) * 2 + y1 the 4x4 patch's row, so
// the 2x2 merges of the later stages take four consecutive rows. One pass over the bytes
// replaces the shift, the conversion and the first permute.
torch::Tensor cnnPatchRows(const uint8_t* bytes, int64_t n, int64_t side, const int64_t* dy, const int64_t* dx, int pad);
// The same images as float [n, 1, side, side] in [0, 1], shifted as above (other encoders).
torch::Tensor shiftedImages(const uint8_t* bytes, int64_t n, int64_t side, const int64_t* dy, const int64_t* dx, int pad);

torch::nn::Sequential mlp(int64_t in, int64_t hidden, int64_t out);

// Tanh-squashed Gaussian policy over the 5 probe motions.
struct ActorImpl : torch::nn::Module {
    ActorImpl(int64_t in, int64_t hidden, int64_t actions);
    // Returns (action in (-1, 1), log-probability [N]) for a reparametrised sample, or the
    // squashed mean (log-prob of the mean) when deterministic.
    std::pair<torch::Tensor, torch::Tensor> sample(torch::Tensor features, bool deterministic, torch::Generator& gen);
    torch::nn::Sequential net{nullptr};
    int64_t actions;
};
TORCH_MODULE(Actor);

} // namespace teesim::rl
