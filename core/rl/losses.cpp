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
    namespace F = torch::nn::functional;
    const auto padded = F::pad(images, F::PadFuncOptions({pad, pad, pad, pad}).mode(torch::kReplicate));
    // Integer shifts as a gather: per-image row and column offsets.
    // Offsets drawn on the CPU generator (reproducible on any device), then moved.
    const auto cpuLong = torch::TensorOptions().dtype(torch::kLong);
    const auto opts = cpuLong.device(images.device());
    const auto dy = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong).to(images.device());
    const auto dx = torch::randint(0, 2 * pad + 1, {n}, gen, cpuLong).to(images.device());
    const auto rows = (torch::arange(h, opts).view({1, h}) + dy.view({n, 1}));  // [N, H]
    const auto cols = (torch::arange(w, opts).view({1, w}) + dx.view({n, 1}));  // [N, W]
    const int64_t c = images.size(1), hp = padded.size(2), wp = padded.size(3);
    auto out = padded.gather(2, rows.view({n, 1, h, 1}).expand({n, c, h, wp}));   // [N, C, H, Wp]
    out = out.gather(3, cols.view({n, 1, 1, w}).expand({n, c, h, w}));            // [N, C, H, W]
    return out;
}

} // namespace teesim::rl
