// rollout.cpp — open-loop unroll of a checkpoint over given inputs.
#include "eval/plan/rollout.h"

#include <cmath>
#include <filesystem>
#include <vector>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "data/checkpoint.h"
#include "data/hdf5_util.h"
#include "eval/plan/unroll.h"

namespace jwm {

void rollout_run(const RolloutOptions& o) {
  // By identity, not path string: "./in.h5" or a symlink to the inputs must not be overwritten.
  file_check_not_input("--out", o.out,
                       {{"--inputs", o.inputs}, {"--checkpoint", o.checkpoint + "/model.safetensors"},
                        {"--checkpoint", o.checkpoint + "/model.json"}, {"--checkpoint", o.checkpoint + "/norm_stats.json"}});
  file_check_dir_disjoint("--out", o.out, "--checkpoint", o.checkpoint);  // never a file inside the checkpoint
  const ModelCheckpoint ck = model_checkpoint_read(o.checkpoint, o.trust_unverified ? Unverified::trust : Unverified::refuse);
  const PredictorConfig& c = ck.w.cfg;
  const int64_t wmax = std::min<int64_t>(ck.meta.train_frames, c.frames) - 1;
  JWM_CHECK(o.window >= 1 && o.window <= wmax, "--window {}: expected 1..{} (the checkpoint's W)", o.window, wmax);
  const h5::Loc in = h5::file_open(o.inputs, false);
  const auto zd = h5::dset_expect(in, "z", h5::Dtype::f32, {-1, c.N, c.encoder_dim});
  const int64_t B = int64_t(zd[0]);
  const auto ad = h5::dset_expect(in, "actions", h5::Dtype::f32, {B, -1, c.action_dim});
  const int64_t L = int64_t(ad[1]);
  JWM_CHECK(B >= 1 && L >= 1, "{}: z has {} samples and actions {} steps: expected >= 1 each", o.inputs, B, L);
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), A = c.action_dim;
  std::vector<float> z(static_cast<std::size_t>(B * V)), a(static_cast<std::size_t>(B * L * A));
  h5::dset_read(in, "z", h5::Dtype::f32, z.data());
  h5::dset_read(in, "actions", h5::Dtype::f32, a.data());
  std::vector<float> q;
  if (c.proprio != ProprioMode::none) {
    h5::dset_expect(in, "q", h5::Dtype::f32, {B, c.proprio_dim});
    q.resize(static_cast<std::size_t>(B * c.proprio_dim));
    h5::dset_read(in, "q", h5::Dtype::f32, q.data());
    for (int64_t b = 0; b < B; ++b)
      for (int64_t k = 0; k < c.proprio_dim; ++k) {
        float& v = q[std::size_t(b * c.proprio_dim + k)];
        JWM_CHECK(std::isfinite(v), "{}: q[{}, {}] is not finite", o.inputs, b, k);
        v = (v - ck.meta.stats.proprio_mean[std::size_t(k)]) / ck.meta.stats.proprio_std[std::size_t(k)];
      }
  }
  for (float v : z) JWM_CHECK(std::isfinite(v), "{}: z has a non-finite value", o.inputs);
  for (float v : a) JWM_CHECK(std::isfinite(v), "{}: actions has a non-finite value", o.inputs);

  feature_stats_apply(ck.meta.stats, z.data(), B);  // inputs and outputs are raw features, as the encoder gives
  MatmulCtx mm;
  std::vector<float> vis(static_cast<std::size_t>(B * L * V)), prop(static_cast<std::size_t>(B * L * std::max<int64_t>(Pq, 1)));
  rollout_unroll(mm, ck, z.data(), q.empty() ? nullptr : q.data(), a.data(), B, L, o.window, vis.data(),
                 Pq ? prop.data() : nullptr);
  const std::string tmp = file_partial_path(o.out);
  {
    const h5::Loc f = h5::file_create(tmp);
    // Chunked per sample so each dataset carries HDF5's Fletcher-32 checksum (hdf5_util adds it to chunked sets).
    const hsize_t Bh = hsize_t(B), Lh = hsize_t(L), Nh = hsize_t(c.N), Eh = hsize_t(c.encoder_dim);
    h5::dset_write(f, "vis", {h5::Dtype::f32, {Bh, Lh, Nh, Eh}, {1, Lh, Nh, Eh}, 0}, vis.data());
    if (Pq) h5::dset_write(f, "prop", {h5::Dtype::f32, {Bh, Lh, hsize_t(Pq)}, {1, Lh, hsize_t(Pq)}, 0}, prop.data());
    h5::attr_write_str(f, "checkpoint", o.checkpoint);
    h5::attr_write_i64(f, "window", o.window);
  }
  h5::file_seal(tmp);
  file_publish(tmp, o.out);
}

void rollout_unroll(MatmulCtx& mm, const ModelCheckpoint& ck, const float* z_std, const float* q, const float* a,
                    int64_t B, int64_t L, int64_t window, float* vis, float* prop) {
  const PredictorConfig& c = ck.w.cfg;
  const int64_t wmax = std::min<int64_t>(ck.meta.train_frames, c.frames) - 1;
  JWM_CHECK(window >= 1 && window <= wmax, "window W^p = {}: expected 1..{} (the checkpoint's W)", window, wmax);
  JWM_CHECK(c.proprio == ProprioMode::none || q, "rollout: the predictor takes proprio, none given");
  const int64_t V = c.N * c.encoder_dim, Pq = predictor_proprio_floats(c), F = L + 1;
  std::vector<float> sv(static_cast<std::size_t>(B * F * V)), sp(static_cast<std::size_t>(B * F * std::max<int64_t>(Pq, 1)));
  std::vector<float> qe(static_cast<std::size_t>(B * std::max<int64_t>(Pq, 1)));
  if (Pq) predictor_encode_proprio(mm, qe.data(), ck.w, q, B);
  for (int64_t b = 0; b < B; ++b) {
    std::copy(z_std + b * V, z_std + (b + 1) * V, sv.begin() + b * F * V);
    if (Pq) std::copy(qe.begin() + b * Pq, qe.begin() + (b + 1) * Pq, sp.begin() + b * F * Pq);
  }
  auto acts = predictor_acts_make<float>(c, B, window, false);
  UnrollScratch<float> scr;
  predictor_unroll_forward(mm, acts, ck.w, sv.data(), sp.data(), a, B, L, window, scr);
  for (int64_t b = 0; b < B; ++b) {
    std::copy(sv.begin() + (b * F + 1) * V, sv.begin() + (b + 1) * F * V, vis + b * L * V);
    if (Pq && prop) std::copy(sp.begin() + (b * F + 1) * Pq, sp.begin() + (b + 1) * F * Pq, prop + b * L * Pq);
  }
  feature_stats_unapply(ck.meta.stats, vis, B * L);
}

}  // namespace jwm
