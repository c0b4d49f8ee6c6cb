#include "rl/networks.h"

#include <cmath>

namespace teesim::rl {

namespace nn = torch::nn;

// ReLU as clamp_min: in this libtorch build torch::relu runs ~70x slower than clamp_min on
// CPU (25 ms vs 0.36 ms for 2M floats, measured), and the encoder applies it to every
// activation.
namespace {
torch::Tensor fastRelu(const torch::Tensor& x) { return x.clamp_min(0.0); }
} // namespace

nn::Functional reluModule() { return nn::Functional([](torch::Tensor x) { return fastRelu(x); }); }

// Linear over the last dimension, computed on a 2-D view: the same product on a 4-D tensor
// took 23x longer here (33 ms vs 1.5 ms).
torch::Tensor linearLastDim(nn::Linear& layer, const torch::Tensor& x) {
    auto sizes = x.sizes().vec();
    const auto flat = layer->forward(x.reshape({-1, sizes.back()}));
    sizes.back() = flat.size(1);
    return flat.view(sizes);
}

namespace {

struct BasicBlockImpl : nn::Module {
    BasicBlockImpl(int64_t in, int64_t out, int64_t stride) {
        c1 = register_module("c1", nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1).bias(false)));
        b1 = register_module("b1", nn::BatchNorm2d(out));
        c2 = register_module("c2", nn::Conv2d(nn::Conv2dOptions(out, out, 3).padding(1).bias(false)));
        b2 = register_module("b2", nn::BatchNorm2d(out));
        if (stride != 1 || in != out)
            down = register_module("down", nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in, out, 1).stride(stride).bias(false)),
                                                          nn::BatchNorm2d(out)));
    }
    torch::Tensor forward(torch::Tensor x) {
        auto y = fastRelu(b1(c1(x)));
        y = b2(c2(y));
        return fastRelu(y + (down ? down->forward(x) : x));
    }
    nn::Conv2d c1{nullptr}, c2{nullptr};
    nn::BatchNorm2d b1{nullptr}, b2{nullptr};
    nn::Sequential down{nullptr};
};
TORCH_MODULE(BasicBlock);

} // namespace

EncoderImpl::EncoderImpl(const CrlConfig& c) : kind(c.encoder) {
    int64_t flat = 0;
    if (c.encoder == "cnn") {
        // Stages: 4x4 patches -> C, then 2x2 merges -> 2C, 2C. S must be divisible by 16.
        const int64_t ch = c.encoderChannels;
        const int64_t stages[3][3] = {{4, 1, ch}, {2, ch, 2 * ch}, {2, 2 * ch, 2 * ch}};  // patch, in, out
        for (int i = 0; i < 3; ++i) {
            const int64_t p = stages[i][0], in = stages[i][1], out = stages[i][2];
            patchLayers.push_back(register_module("patch" + std::to_string(i), nn::Linear(p * p * in, out)));
            patchSizes.push_back(p);
        }
        const int64_t side = c.observationSize / 16;
        flat = 2 * ch * side * side;
        body = nn::Sequential();
    } else if (c.encoder == "resnet18") {
        body = nn::Sequential(nn::Conv2d(nn::Conv2dOptions(1, 64, 7).stride(2).padding(3).bias(false)), nn::BatchNorm2d(64),
                              reluModule(), nn::MaxPool2d(nn::MaxPool2dOptions(3).stride(2).padding(1)));
        int64_t in = 64;
        for (int64_t out : {64, 128, 256, 512}) {
            body->push_back(BasicBlock(in, out, out == 64 ? 1 : 2));
            body->push_back(BasicBlock(out, out, 1));
            in = out;
        }
        body->push_back(nn::AdaptiveAvgPool2d(nn::AdaptiveAvgPool2dOptions(1)));
        body->push_back(nn::Flatten());
        flat = 512;
    } else {
        const int64_t ch = c.encoderChannels;
        body = nn::Sequential(nn::Conv2d(nn::Conv2dOptions(1, ch, 3).stride(2).padding(1)), reluModule(),
                              nn::Conv2d(nn::Conv2dOptions(ch, ch, 3).stride(2).padding(1)), reluModule(),
                              nn::Conv2d(nn::Conv2dOptions(ch, 2 * ch, 3).stride(2).padding(1)), reluModule(),
                              nn::Conv2d(nn::Conv2dOptions(2 * ch, 2 * ch, 3).stride(2).padding(1)), reluModule(),
                              nn::Flatten());
        const int64_t side = (c.observationSize + 15) / 16;
        flat = 2 * ch * side * side;
    }
    register_module("body", body);
    head = register_module("head", nn::Linear(flat, c.featureDim));
    norm = register_module("norm", nn::LayerNorm(nn::LayerNormOptions({c.featureDim})));
}

torch::Tensor EncoderImpl::forward(torch::Tensor x) {
    if (kind == "cnn") {
        // NHWC patch merging: [N, H, W, C] -> [N, H/p, W/p, p*p*C] -> linear -> ReLU.
        const int64_t n = x.size(0);
        x = x.permute({0, 2, 3, 1});  // [N, S, S, 1]
        for (size_t i = 0; i < patchLayers.size(); ++i) {
            const int64_t p = patchSizes[i], h = x.size(1), w = x.size(2), ch = x.size(3);
            x = x.reshape({n, h / p, p, w / p, p, ch}).permute({0, 1, 3, 2, 4, 5}).reshape({n, h / p, w / p, p * p * ch});
            x = fastRelu(linearLastDim(patchLayers[i], x));
        }
        return torch::tanh(norm(head(x.reshape({n, -1}))));
    }
    x = x.contiguous(torch::MemoryFormat::ChannelsLast);
    return torch::tanh(norm(head(body->forward(x))));
}

nn::Sequential mlp(int64_t in, int64_t hidden, int64_t out) {
    return nn::Sequential(nn::Linear(in, hidden), reluModule(), nn::Linear(hidden, hidden), reluModule(), nn::Linear(hidden, out));
}

ActorImpl::ActorImpl(int64_t in, int64_t hidden, int64_t a) : actions(a) {
    net = register_module("net", mlp(in, hidden, 2 * a));
}

std::pair<torch::Tensor, torch::Tensor> ActorImpl::sample(torch::Tensor features, bool deterministic, torch::Generator& gen) {
    const auto out = net->forward(features);
    const auto mean = out.slice(1, 0, actions);
    const auto logStd = out.slice(1, actions, 2 * actions).clamp(-5.0, 2.0);
    const auto std = logStd.exp();
    // No noise drawn for the deterministic action: the generator is left untouched.
    const auto u = deterministic ? mean
                                 : mean + std * torch::randn(mean.sizes(), gen, torch::TensorOptions().dtype(mean.dtype())).to(mean.device());
    const auto a = torch::tanh(u);
    // Gaussian log-density of u, minus the log-Jacobian of tanh (numerically stable form).
    const double logSqrt2Pi = 0.5 * std::log(2.0 * M_PI);
    auto logp = (-0.5 * ((u - mean) / std).pow(2) - logStd - logSqrt2Pi).sum(1);
    logp = logp - (2.0 * (std::log(2.0) - u - torch::nn::functional::softplus(-2.0 * u))).sum(1);
    return {a, logp};
}

} // namespace teesim::rl
