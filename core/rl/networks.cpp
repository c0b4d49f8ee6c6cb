#include "rl/networks.h"

#include "common/error.h"

#include <algorithm>
#include <cmath>

namespace teesim::rl {

namespace nn = torch::nn;

// ReLU as torch::relu, whose backward is threshold_backward: about twenty times faster than
// clamp_min's backward (ge + where; README, "Learner speed"). What torch::relu once cost here
// were page faults on freshly mapped memory, which the caching CPU allocator
// (cpu_allocator.cpp) removed.
namespace {
torch::Tensor fastRelu(const torch::Tensor& x) { return torch::relu(x); }
} // namespace

nn::Functional reluModule() { return nn::Functional([](torch::Tensor x) { return fastRelu(x); }); }

// Linear over the last dimension, computed on a 2-D view: the same product on a 4-D tensor
// took more than ten times longer in this libtorch build.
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

EncoderImpl::EncoderImpl(const AgentConfig& c) : kind(c.encoder) {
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

namespace {

constexpr int64_t kFirstPatch = 4;  // the cnn's first stage: 4x4 patches, then two 2x2 merges

// Source pixel of output pixel v (row or column) under a shift s in [-pad, pad], edge replicated.
inline int64_t clampedSource(int64_t v, int64_t s, int64_t side) { return std::clamp<int64_t>(v + s, 0, side - 1); }

} // namespace

torch::Tensor cnnPatchRows(const uint8_t* bytes, int64_t n, int64_t side, const int64_t* dy, const int64_t* dx, int pad) {
    TEE_CHECK_EQ(side % 16, 0);
    const int64_t side3 = side / 16, patchesPerImage = (side / kFirstPatch) * (side / kFirstPatch);
    auto out = torch::empty({n * patchesPerImage, kFirstPatch * kFirstPatch});
    float* o = out.data_ptr<float>();
    constexpr float kScale = 1.0f / 255.0f;
    std::vector<int64_t> rowOf(static_cast<size_t>(side)), colOf(static_cast<size_t>(side));
    for (int64_t i = 0; i < n; ++i) {
        const int64_t sy = dy ? dy[i] - pad : 0, sx = dx ? dx[i] - pad : 0;
        for (int64_t v = 0; v < side; ++v) {
            rowOf[size_t(v)] = clampedSource(v, sy, side);
            colOf[size_t(v)] = clampedSource(v, sx, side);
        }
        const uint8_t* img = bytes + i * side * side;
        float* oi = o + i * patchesPerImage * kFirstPatch * kFirstPatch;
        // Row r of this image = ((((Y3 * side3 + X3) * 2 + y2) * 2 + x2) * 2 + y1) * 2 + x1.
        int64_t r = 0;
        for (int64_t Y3 = 0; Y3 < side3; ++Y3)
            for (int64_t X3 = 0; X3 < side3; ++X3)
                for (int64_t y2 = 0; y2 < 2; ++y2)
                    for (int64_t x2 = 0; x2 < 2; ++x2)
                        for (int64_t y1 = 0; y1 < 2; ++y1)
                            for (int64_t x1 = 0; x1 < 2; ++x1, ++r) {
                                const int64_t py = ((Y3 * 2 + y2) * 2 + y1) * kFirstPatch;
                                const int64_t px = ((X3 * 2 + x2) * 2 + x1) * kFirstPatch;
                                float* dst = oi + r * kFirstPatch * kFirstPatch;
                                for (int64_t a = 0; a < kFirstPatch; ++a) {
                                    const uint8_t* src = img + rowOf[size_t(py + a)] * side;
                                    for (int64_t b = 0; b < kFirstPatch; ++b) dst[a * kFirstPatch + b] = float(src[colOf[size_t(px + b)]]) * kScale;
                                }
                            }
    }
    return out;
}

torch::Tensor shiftedImages(const uint8_t* bytes, int64_t n, int64_t side, const int64_t* dy, const int64_t* dx, int pad) {
    auto out = torch::empty({n, 1, side, side});
    float* o = out.data_ptr<float>();
    constexpr float kScale = 1.0f / 255.0f;
    for (int64_t i = 0; i < n; ++i) {
        const int64_t sy = dy ? dy[i] - pad : 0, sx = dx ? dx[i] - pad : 0;
        const uint8_t* img = bytes + i * side * side;
        for (int64_t y = 0; y < side; ++y) {
            const uint8_t* src = img + clampedSource(y, sy, side) * side;
            float* dst = o + (i * side + y) * side;
            for (int64_t x = 0; x < side; ++x) dst[x] = float(src[clampedSource(x, sx, side)]) * kScale;
        }
    }
    return out;
}

torch::Tensor EncoderImpl::forwardPatchRows(const torch::Tensor& rows) {
    TEE_CHECK(kind == "cnn");
    // Rows of stage i hold (image, ..., y_i, x_i): merging the 2x2 children of a patch is a
    // view of four consecutive rows as one, in the (py, px, channel) order of the weights.
    // ReLU in place on each product (its backward needs the product's inputs, not its
    // output): one pass less over the largest activations.
    auto x = patchLayers[0]->forward(rows).relu_();  // [N (S/4)^2, C]
    for (size_t i = 1; i < patchLayers.size(); ++i) {
        const int64_t p = patchSizes[i];
        x = patchLayers[i]->forward(x.reshape({-1, p * p * x.size(1)})).relu_();
    }
    // Last stage rows are (image, Y3, X3): the head's input per image is (Y3, X3, channel).
    const int64_t features = head->weight.size(1);
    return torch::tanh(norm(head(x.reshape({-1, features}))));
}

torch::Tensor EncoderImpl::forward(torch::Tensor x) {
    if (kind == "cnn") {
        // Images [N, 1, S, S] -> hierarchical 4x4 patch rows (one copy of the input), then the
        // copy-free stages.
        const int64_t n = x.size(0), s = x.size(2), s3 = s / 16;
        TEE_CHECK_EQ(s % 16, 0);
        // y = ((Y3 * 2 + y2) * 2 + y1) * 4 + a, likewise x: split each axis into its digits.
        auto rows = x.reshape({n, s3, 2, 2, kFirstPatch, s3, 2, 2, kFirstPatch})
                        //      0   1  2  3  4            5  6  7  8
                        .permute({0, 1, 5, 2, 6, 3, 7, 4, 8})  // n, Y3, X3, y2, x2, y1, x1, a, b
                        .reshape({-1, kFirstPatch * kFirstPatch});
        return forwardPatchRows(rows);
    }
    x = x.contiguous(torch::MemoryFormat::ChannelsLast);
    return torch::tanh(norm(head(body->forward(x))));
}

torch::Tensor EncoderImpl::forwardReference(torch::Tensor x) {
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
