#pragma once
// Networks of the CRL agent (internal to core/rl: includes libtorch).

#include "rl/crl_config.h"

#include <torch/torch.h>

namespace teesim::rl {

// Image encoder: [N, 1, S, S] in [0, 1] -> [N, featureDim].
//  "cnn" (CPU default): a patch-merging CNN of convolutions whose stride equals their kernel
//     (4x4/4, then 2x2/2 twice), computed as GEMMs on non-overlapping patches in NHWC. Forward
//     and backward are plain matrix products, which libtorch runs fast on a CPU; overlapping
//     3x3 convolutions pay a slow input-gradient path there (DESIGN.md section 5).
//  "conv3x3": four 3x3 stride-2 convolutions (channels_last), the classic small encoder.
//  "resnet18": ResNet-18 with a one-channel stem, for GPUs.
struct EncoderImpl : torch::nn::Module {
    explicit EncoderImpl(const CrlConfig& c);
    torch::Tensor forward(torch::Tensor x);
    std::string kind;
    std::vector<torch::nn::Linear> patchLayers;  // "cnn": one per stage
    std::vector<int64_t> patchSizes;
    torch::nn::Sequential body{nullptr};
    torch::nn::Linear head{nullptr};
    torch::nn::LayerNorm norm{nullptr};
};
TORCH_MODULE(Encoder);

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
