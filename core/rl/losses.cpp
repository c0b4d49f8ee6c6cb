#include "rl/losses.h"

#include "common/error.h"

namespace teesim::rl {

torch::Tensor infoNceLoss(const torch::Tensor& logits) {
    TEE_CHECK_EQ(logits.dim(), 2);
    TEE_CHECK_EQ(logits.size(0), logits.size(1));
    const auto labels = torch::arange(logits.size(0), torch::TensorOptions().dtype(torch::kLong).device(logits.device()));
    const auto rows = torch::nn::functional::cross_entropy(logits, labels);
    const auto cols = torch::nn::functional::cross_entropy(logits.t(), labels);
    return 0.5 * (rows + cols);
}

double criticAccuracy(const torch::Tensor& logits) {
    torch::NoGradGuard ng;
    const auto labels = torch::arange(logits.size(0), torch::TensorOptions().dtype(torch::kLong).device(logits.device()));
    return logits.argmax(1).eq(labels).to(torch::kFloat).mean().item<double>();
}

torch::Tensor augmentedLogits(const std::vector<torch::Tensor>& phis, const std::vector<torch::Tensor>& psis) {
    TEE_CHECK(!phis.empty() && !psis.empty());
    // mean_k,l phi_k psi_l^T = (mean_k phi_k)(mean_l psi_l)^T: bilinear, so K^2 products
    // collapse into one (same value, K^2 times fewer GEMMs).
    const auto phiMean = torch::stack(phis).mean(0);  // [N, D]
    const auto psiMean = torch::stack(psis).mean(0);  // [N, D]
    return torch::mm(phiMean, psiMean.t());           // [N, N]
}

torch::Tensor randomShift(const torch::Tensor& images, int pad, torch::Generator& gen) {
    TEE_CHECK_EQ(images.dim(), 4);
    if (pad <= 0) return images;
    const int64_t n = images.size(0), h = images.size(2), w = images.size(3);
    // Offsets drawn on the CPU generator (reproducible on any device). Each image is cropped
    // from its edge-replicated extension by clamped row/column indices, one image at a time:
    // batched pad and gather kernels were several times slower per call in this libtorch build
    // than the per-image index_select loop.
    const auto cpuLong = torch::TensorOptions().dtype(torch::kLong);
    const auto dy = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong);
    const auto dx = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong);
    const auto ay = dy.accessor<int64_t, 1>(), ax = dx.accessor<int64_t, 1>();
    const auto idxOpts = cpuLong.device(images.device());
    const auto baseRows = torch::arange(h, idxOpts), baseCols = torch::arange(w, idxOpts);
    auto out = torch::empty_like(images);
    for (int64_t i = 0; i < n; ++i) {
        const auto rows = (baseRows + (ay[i] - pad)).clamp(0, h - 1);
        const auto cols = (baseCols + (ax[i] - pad)).clamp(0, w - 1);
        out[i].copy_(images[i].index_select(1, rows).index_select(2, cols));
    }
    return out;
}

} // namespace teesim::rl
