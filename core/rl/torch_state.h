#pragma once
// Shared plumbing of the libtorch agents (internal to core/rl): images to tensors, target
// network updates, and the model / checkpoint file contents (weights, optimisers, update
// counter, generator) inside the common model-file container.

#include "common/json_util.h"
#include "rl/agent_config.h"
#include "rl/model_info.h"

#include <torch/torch.h>

#include <string>
#include <utility>
#include <vector>

namespace teesim::rl {

// uint8 images [N, S, S] -> float [N, 1, S, S] in [0, 1] on `device`.
torch::Tensor imagesToTensor(const uint8_t* bytes, int64_t n, int64_t side, torch::Device device);

// dst <- src (parameters and buffers), and dst <- (1 - tau) dst + tau src (parameters).
void hardCopy(const torch::nn::Module& src, torch::nn::Module& dst);
void polyakUpdate(torch::nn::Module& src, torch::nn::Module& dst, double tau);
// dst <- the element-wise mean of srcs' parameters and floating-point buffers (integer
// buffers are copied from the first); all modules must have the same structure.
void averageInto(const std::vector<const torch::nn::Module*>& srcs, torch::nn::Module& dst);

class DataParallel;
// One optimiser step on a loss: zero the gradients, backward, (with `dp`: average the
// gradients over the ranks), step.
void minimise(torch::optim::Optimizer& optimizer, const torch::Tensor& loss, DataParallel* dp = nullptr);
// Sets the learning rate of every parameter group of an Adam optimiser.
void setAdamLearningRate(torch::optim::Optimizer& optimizer, double lr);
// Every rank <- rank 0's parameters and buffers of `root`.
void broadcastModule(DataParallel& dp, torch::nn::Module& root);

// What an agent saves: its module tree, and for checkpoints its optimisers (by name), its
// update counter and its generator.
struct TorchState {
    torch::nn::Module* root = nullptr;
    std::vector<std::pair<std::string, torch::optim::Optimizer*>> optimizers;
    int64_t* updates = nullptr;
    torch::Generator* generator = nullptr;
};

void saveAgentFile(const std::string& path, const AgentConfig& config, const TorchState& state, const Json& extra,
                   bool checkpoint);
// Validates the header against `config` (agent family and network shapes must match), loads
// the weights and, for a checkpoint unless weightsOnly, the rest. Returns the header's extra.
Json loadAgentFile(const ModelFile& file, const AgentConfig& config, TorchState& state, torch::Device device,
                   bool weightsOnly);

} // namespace teesim::rl
