#pragma once
// Contrastive losses of CRL (internal to core/rl: includes libtorch).

#include <torch/torch.h>

namespace teesim::rl {

// InfoNCE on an N x N logits matrix whose diagonal holds the positives: the mean of the
// row-wise and the column-wise cross-entropy with labels on the diagonal (the symmetric
// contrastive loss of CRL; Amadou et al. 2024, eq. 2).
// logits: [N, N]
torch::Tensor infoNceLoss(const torch::Tensor& logits);

// Share of rows whose largest logit is the diagonal one (the critic's "accuracy").
double criticAccuracy(const torch::Tensor& logits);

// Data-augmented logits: phis[k] = phi(o shifted k, a) [N, D], psis[l] = psi(g shifted l) [N, D];
// returns the mean over all K^2 pairs of phis[k] psis[l]^T, [N, N] (Amadou et al. 2024, eq. 3).
torch::Tensor augmentedLogits(const std::vector<torch::Tensor>& phis, const std::vector<torch::Tensor>& psis);

// Random shifts (DrQ-style): each image shifted by a random offset in [-pad, pad] per axis with
// edge replication (= a crop of the edge-padded image at [0, 2 pad]). images: [N, C, H, W].
torch::Tensor randomShift(const torch::Tensor& images, int pad, torch::Generator& gen);

} // namespace teesim::rl
