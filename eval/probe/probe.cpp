// probe.cpp — `jwm probe`: inputs and split, the rows each readout is fit and scored on, the predictor's k-step rows,
// and the CSV / PNG / table outputs.
#include "eval/probe/probe.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "base/check.h"
#include "base/file_atomic.h"
#include "base/file_identity.h"
#include "base/rng.h"
#include "data/checkpoint.h"
#include "data/feature_cache.h"
#include "data/loader.h"
#include "data/slices.h"
#include "data/trajectory.h"
#include "eval/plan/rollout.h"
#include "eval/probe/probe_targets.h"
#include "model/matmul.h"

namespace jwm {

namespace {

// Frames (rows) of a set of episodes: features x (n, D), targets y (n, K), and the episode of each row.
struct ProbeRows {
  int64_t n = 0;
  std::vector<float> x;
  std::vector<double> y;
  std::vector<int64_t> episode;
};

// Where the state comes from: the cache's copy, or --data after it is shown to be the cache's source.
class StateSource {
 public:
  StateSource(const FeatureCacheReader& cache, const std::string& data) : cache_(cache) {
    const FeatureCacheInfo& ci = cache.info();
    if (data.empty()) {
      JWM_CHECK(ci.state_dim > 0, "--cache {}: holds no simulator state (state_dim 0): expected a cache of a simulated "
                "dataset", ci.path);
      return;
    }
    traj_ = std::make_unique<TrajectoryReader>(data);
    // By identity first (the path the cache recorded, resolved now); else by content, which reads the whole file.
    const auto a = file_id(data), b = ci.source_path.empty() ? std::nullopt : file_id(ci.source_path);
    if (!(a && b && *a == *b)) {
      const std::string h = trajectory_content_hash(data);
      JWM_CHECK(h == ci.source_hash, "--data {}: is not the dataset --cache {} was built from (content hash {}, the "
                "cache's source_hash {} of {})", data, ci.path, h.substr(0, 16), ci.source_hash.substr(0, 16),
                ci.source_path);
    }
    const TrajectoryInfo& ti = traj_->info();
    JWM_CHECK(ti.n_episodes == ci.n_episodes && ti.state_dim == ci.state_dim && ti.env == ci.env,
              "--data {}: {} episodes of '{}' with state_dim {}, the cache has {} of '{}' with {}", data, ti.n_episodes,
              ti.env, ti.state_dim, ci.n_episodes, ci.env, ci.state_dim);
  }
  // (T, S)
  std::vector<float> read(int64_t ep) const {
    if (!traj_) return cache_.read_state(ep);
    JWM_CHECK(traj_->episode_length(ep) == cache_.episode_length(ep), "--data: episode {} has {} frames, the cache {}",
              ep, traj_->episode_length(ep), cache_.episode_length(ep));
    return traj_->read_episode(ep, false).state;
  }

 private:
  const FeatureCacheReader& cache_;
  std::unique_ptr<TrajectoryReader> traj_;
};

// Every stride-th frame of each episode: its flattened features and targets.
ProbeRows rows_of_frames(const FeatureCacheReader& cache, const StateSource& states, const ProbeTask& task,
                         const std::vector<int64_t>& episodes, int64_t stride) {
  const FeatureCacheInfo& ci = cache.info();
  const int64_t V = int64_t(ci.n_tokens) * ci.width, S = ci.state_dim, K = int64_t(task.targets.size());
  ProbeRows r;
  std::vector<float> z;
  std::vector<double> y;
  for (int64_t ep : episodes) {
    const int64_t T = cache.episode_length(ep);
    z.resize(std::size_t(T * V)), y.resize(std::size_t(T * K));
    cache.read_episode_features(z.data(), ep);
    const std::vector<float> s = states.read(ep);
    probe_targets_compute(y.data(), task, s.data(), T, S);
    for (int64_t t = 0; t < T; t += stride) {
      r.x.insert(r.x.end(), z.begin() + t * V, z.begin() + (t + 1) * V);
      r.y.insert(r.y.end(), y.begin() + t * K, y.begin() + (t + 1) * K);
      r.episode.push_back(ep);
      ++r.n;
    }
  }
  for (float v : r.x) JWM_CHECK(std::isfinite(v), "--cache {}: a feature is not finite", ci.path);
  return r;
}

// The readouts fit on the training rows (inner split by episode), then applied to any rows.
struct Readouts {
  std::unique_ptr<RidgeReadout> ridge;
  std::unique_ptr<MlpReadout> mlp;
};

void score_rows(std::vector<ProbeRow>& out, const Readouts& ro, const ProbeTask& task, const std::string& source,
                const ProbeRows& r) {
  const int64_t K = int64_t(task.targets.size());
  std::vector<double> yhat(std::size_t(r.n * K));
  auto add = [&](const char* name, const std::vector<std::string>& selected) {
    const std::vector<ProbeScore> s = probe_score(yhat.data(), r.y.data(), r.n, K);
    for (int64_t k = 0; k < K; ++k)
      out.push_back({source, name, task.targets[std::size_t(k)].name, s[std::size_t(k)], selected[std::size_t(k)]});
  };
  if (ro.ridge) {
    probe_ridge_predict(yhat.data(), *ro.ridge, r.x.data(), r.n);
    std::vector<std::string> sel;
    for (double l : ro.ridge->lambda) sel.push_back(fmt::format("lambda={:g}", l));
    add("ridge", sel);
  }
  if (ro.mlp) {
    probe_mlp_predict(yhat.data(), *ro.mlp, r.x.data(), r.n);
    add("mlp", std::vector<std::string>(std::size_t(K), fmt::format("epoch={}", ro.mlp->epoch)));
  }
}

// Before any work: the feature rows (training rows twice: as read and standardized, held-out rows once) and the
// ridge system (min(n, D)² doubles) must fit in --memory-gb; a DINO cache (D = 98 304) needs a --stride.
void check_memory(const FeatureCacheReader& cache, const DataSplit& split, const ProbeOptions& o, int64_t D) {
  auto rows = [&](const std::vector<int64_t>& eps) {
    int64_t n = 0;
    for (int64_t ep : eps) n += (cache.episode_length(ep) + o.stride - 1) / o.stride;
    return n;
  };
  const int64_t n = rows(split.train), nv = rows(split.val), m = std::min(n, D);
  const double gb = (double(2 * n + nv) * double(D) * 4 + (o.ridge ? double(m) * double(m) * 8 : 0)) / 1e9;
  JWM_CHECK(gb <= o.memory_gb, "probe: {} training and {} held-out frames of {} features (and a ridge system of {}^2) "
            "need {:.1f} GB, more than --memory-gb {:g}: expected a larger --stride (now {})", n, nv, D, m, gb,
            o.memory_gb, o.stride);
}

// Before any work: some held-out episode must hold a context and k model steps (k·f env steps after it, and the f
// actions of the training slice's last chunk).
void check_k_fits(const FeatureCacheReader& cache, const std::vector<int64_t>& episodes, int k, int f) {
  const SliceSpec spec{k + 1, f};
  int64_t longest = 0;
  for (int64_t ep : episodes) longest = std::max(longest, cache.episode_length(ep));
  JWM_CHECK(slice_count(longest, spec) > 0, "--k {}: a context and {} steps at frameskip {} need {} frames, the longest "
            "held-out episode has {}: expected a smaller --k", k, k, f, spec.span(), longest);
}

// The predicted features of every held-out context (every stride-th slice start) after 1..k steps, paired with the
// true targets of the frames they predict: one ProbeRows per step (0..k−1); then k more with the context's own true
// features against the same targets (k..2k−1): the copy-last-frame baseline, what a predictor that never moves the
// state would score.
std::vector<ProbeRows> rows_of_predictions(const FeatureCacheReader& cache, const StateSource& states,
                                           const ProbeTask& task, const ModelCheckpoint& ck,
                                           const std::vector<int64_t>& episodes, const ProbeOptions& o) {
  const FeatureCacheInfo& ci = cache.info();
  const int64_t V = int64_t(ci.n_tokens) * ci.width, S = ci.state_dim, K = int64_t(task.targets.size());
  const int f = ck.meta.frameskip, L = o.k;
  const SliceSpec spec{L + 1, f};  // the context frame, then L model steps of f env actions
  FeatureCacheSliceSource src(cache);
  const SliceAssembler assembler(src, spec, ck.meta.stats, episodes);  // the checkpoint's normalization
  std::vector<SliceRef> refs;
  for (int64_t ep : episodes)
    for (int64_t s = 0; s < slice_count(cache.episode_length(ep), spec); s += o.stride) refs.push_back({ep, s});
  check_k_fits(cache, episodes, L, f);
  std::vector<ProbeRows> out(static_cast<std::size_t>(2 * L));
  std::map<int64_t, std::vector<double>> targets;  // per episode (T, K)
  MatmulCtx mm;
  constexpr int64_t kContexts = 64;  // contexts per unroll call
  Batch b;
  std::vector<float> z0, q0, a, vis, raw(static_cast<std::size_t>(V));
  for (std::size_t r0 = 0; r0 < refs.size(); r0 += kContexts) {
    const std::vector<SliceRef> chunk(refs.begin() + long(r0), refs.begin() + long(std::min(refs.size(), r0 + kContexts)));
    assembler.assemble(b, chunk);
    const int64_t B = b.B, A = b.A, Q = b.Q;
    z0.resize(std::size_t(B * V)), q0.resize(std::size_t(B * Q)), a.resize(std::size_t(B * L * A));
    vis.resize(std::size_t(B * L * V));
    for (int64_t i = 0; i < B; ++i) {  // frame 0 of each slice is the context; its actions 0..L−1 drive the unroll
      std::copy_n(b.z.begin() + i * (L + 1) * V, V, z0.begin() + i * V);
      std::copy_n(b.q.begin() + i * (L + 1) * Q, Q, q0.begin() + i * Q);
      std::copy_n(b.a.begin() + i * (L + 1) * A, L * A, a.begin() + i * L * A);
    }
    rollout_unroll(mm, ck, z0.data(), Q ? q0.data() : nullptr, a.data(), B, L, o.window, vis.data(), nullptr);
    for (int64_t i = 0; i < B; ++i) {
      const SliceRef& ref = chunk[std::size_t(i)];
      auto it = targets.find(ref.episode);
      if (it == targets.end()) {
        const int64_t T = cache.episode_length(ref.episode);
        std::vector<double> y(std::size_t(T * K));
        const std::vector<float> s = states.read(ref.episode);
        probe_targets_compute(y.data(), task, s.data(), T, S);
        it = targets.emplace(ref.episode, std::move(y)).first;
      }
      cache.read_features(raw.data(), ref.episode, {ref.start});
      for (int64_t j = 0; j < L; ++j) {
        const int64_t t = ref.start + (j + 1) * f;  // the frame step j+1 predicts
        for (ProbeRows* r : {&out[std::size_t(j)], &out[std::size_t(L + j)]}) {
          if (r == &out[std::size_t(j)])
            r->x.insert(r->x.end(), vis.begin() + (i * L + j) * V, vis.begin() + (i * L + j + 1) * V);
          else
            r->x.insert(r->x.end(), raw.begin(), raw.end());
          r->y.insert(r->y.end(), it->second.begin() + t * K, it->second.begin() + (t + 1) * K);
          r->episode.push_back(ref.episode);
          ++r->n;
        }
      }
    }
  }
  for (const ProbeRows& r : out)
    for (float v : r.x) JWM_CHECK(std::isfinite(v), "--checkpoint {}: a predicted feature is not finite", o.checkpoint);
  return out;
}

}  // namespace

std::vector<ProbeRow> probe_run(const ProbeOptions& o) {
  namespace fs = std::filesystem;
  JWM_CHECK(o.ridge || o.mlp, "--readouts: expected ridge, mlp or both");
  JWM_CHECK(o.val_fraction == -1 || (o.val_fraction > 0 && o.val_fraction < 1), "--val-fraction {}: expected a "
            "number in (0, 1)", o.val_fraction);
  JWM_CHECK(o.stride >= 1, "--stride {}: expected >= 1", o.stride);
  JWM_CHECK(o.k >= 1 && o.k <= 6, "--k {}: expected 1..6", o.k);
  file_check_dir_not_input("--out", o.out, {"probe.csv", "probe.png"},
                           {{"--cache", o.cache}, {"--data", o.data}, {"--checkpoint", o.checkpoint}});
  file_check_dir_disjoint("--out", o.out, "--checkpoint", o.checkpoint);
  auto say = [&](const std::string& s) {
    if (!o.quiet) std::fprintf(stderr, "probe: %s\n", s.c_str());
  };

  const FeatureCacheReader cache(o.cache);
  const FeatureCacheInfo& ci = cache.info();
  const ProbeTask& task = probe_task_find(o.task, ci.env, ci.state_dim);
  const StateSource states(cache, o.data);

  std::unique_ptr<ModelCheckpoint> ck;
  DataConfig dc;  // the trainer's split defaults
  double val_fraction = 1 - dc.split_ratio;
  uint64_t seed = dc.seed;
  if (!o.checkpoint.empty()) {
    ck = std::make_unique<ModelCheckpoint>(
        model_checkpoint_read(o.checkpoint, o.trust_unverified ? Unverified::trust : Unverified::refuse));
    feature_cache_check_matches(cache, ck->meta.encoder);
    const PredictorConfig& c = ck->w.cfg;
    JWM_CHECK(c.action_dim == int64_t(ck->meta.frameskip) * ci.action_dim, "--checkpoint {}: takes model actions of "
              "{} values, the cache's {} env actions x frameskip {} give {}", o.checkpoint, c.action_dim, ci.action_dim,
              ck->meta.frameskip, int64_t(ck->meta.frameskip) * ci.action_dim);
    const int64_t wmax = std::min<int64_t>(ck->meta.train_frames, c.frames) - 1;
    JWM_CHECK(o.window >= 1 && o.window <= wmax, "--window {}: expected 1..{} (the checkpoint's W)", o.window, wmax);
    // Held out by default: the episodes the predictor was validated on, not trained on (the split of its run).
    const nlohmann::json& d = ck->meta.run_config.contains("data") ? ck->meta.run_config["data"] : nlohmann::json();
    if (d.contains("split_ratio") && d["split_ratio"].is_number()) val_fraction = 1 - d["split_ratio"].get<double>();
    if (d.contains("seed") && d["seed"].is_number_integer() && d["seed"].get<int64_t>() >= 0)
      seed = d["seed"].get<uint64_t>();
  }
  if (o.val_fraction != -1) val_fraction = o.val_fraction;
  if (o.seed != -1) seed = uint64_t(o.seed);

  const DataSplit split = split_train_val(ci.n_episodes, 1 - val_fraction, seed);
  JWM_CHECK(split.train.size() >= 2 && !split.val.empty(), "--val-fraction {}: {} episodes split into {} training and "
            "{} held-out: expected >= 2 and >= 1", val_fraction, ci.n_episodes, split.train.size(), split.val.size());
  // The inner split (λ, MLP epoch) divides the training episodes again, by a seed of its own.
  if (ck) check_k_fits(cache, split.val, o.k, ck->meta.frameskip);
  check_memory(cache, split, o, int64_t(ci.n_tokens) * ci.width);
  const DataSplit inner = split_train_val(int64_t(split.train.size()), 0.8, rng_key(seed, 0x494e4e4552));  // "INNER"
  const ProbeRows train = rows_of_frames(cache, states, task, split.train, o.stride);
  const ProbeRows val = rows_of_frames(cache, states, task, split.val, o.stride);
  std::vector<uint8_t> inner_val(std::size_t(train.n), 0);
  for (int64_t i = 0; i < train.n; ++i)
    for (int64_t j : inner.val) inner_val[std::size_t(i)] |= train.episode[std::size_t(i)] == split.train[std::size_t(j)];
  const int64_t V = int64_t(ci.n_tokens) * ci.width, K = int64_t(task.targets.size());
  say(fmt::format("{} ({} targets) on {} features per frame: {} training frames of {} episodes, {} held-out frames of "
                  "{} episodes (val fraction {:g}, seed {})", task.task, K, V, train.n, split.train.size(), val.n,
                  split.val.size(), val_fraction, seed));

  Readouts ro;
  if (o.ridge) {
    ro.ridge = std::make_unique<RidgeReadout>(probe_ridge_fit(train.x.data(), train.y.data(), inner_val, train.n, V, K));
    say("ridge fit");
  }
  if (o.mlp) {
    ro.mlp = std::make_unique<MlpReadout>(
        probe_mlp_fit(train.x.data(), train.y.data(), inner_val, train.n, V, K, o.mlp_options));
    say(fmt::format("mlp fit (kept epoch {} of {})", ro.mlp->epoch, o.mlp_options.epochs));
  }
  std::vector<ProbeRow> rows;
  score_rows(rows, ro, task, "features", val);
  if (ck) {
    const std::vector<ProbeRows> pred = rows_of_predictions(cache, states, task, *ck, split.val, o);
    say(fmt::format("predictor unrolled from {} held-out contexts, {} steps", pred[0].n, o.k));
    for (int j = 0; j < o.k; ++j) score_rows(rows, ro, task, fmt::format("pred_k{}", j + 1), pred[std::size_t(j)]);
    for (int j = 0; j < o.k; ++j) score_rows(rows, ro, task, fmt::format("copy_k{}", j + 1), pred[std::size_t(o.k + j)]);
  }

  const std::string csv = probe_csv(rows), png = probe_png(rows);
  fs::create_directories(o.out);
  file_write_atomic((fs::path(o.out) / "probe.png").string(), png);
  file_write_atomic((fs::path(o.out) / "probe.csv").string(), csv);  // last: a probe.csv means the run finished
  return rows;
}

std::string probe_csv(const std::vector<ProbeRow>& rows) {
  std::string s = "source,readout,target,r2,rmse,n,selected\n";
  for (const ProbeRow& r : rows)
    s += fmt::format("{},{},{},{:.6f},{:.6g},{},{}\n", r.source, r.readout, r.target, r.score.r2, r.score.rmse,
                     r.score.n, r.selected);
  return s;
}

namespace {

// First-appearance order of a field over the rows.
template <class F>
std::vector<std::string> distinct(const std::vector<ProbeRow>& rows, F field) {
  std::vector<std::string> out;
  for (const ProbeRow& r : rows)
    if (std::find(out.begin(), out.end(), field(r)) == out.end()) out.push_back(field(r));
  return out;
}

}  // namespace

std::string probe_table(const std::vector<ProbeRow>& rows) {
  const auto targets = distinct(rows, [](const ProbeRow& r) { return r.target; });
  std::string s = "| source | readout |", rule = "|---|---|";
  for (const auto& t : targets) s += " " + t + " R² (RMSE) |", rule += "---|";
  s += "\n" + rule + "\n";
  std::string key;
  for (const ProbeRow& r : rows) {
    if (r.source + r.readout != key) {
      if (!key.empty()) s += "\n";
      key = r.source + r.readout;
      s += "| " + r.source + " | " + r.readout + " |";
    }
    s += fmt::format(" {:.3f} ({:.3g}) |", r.score.r2, r.score.rmse);
  }
  return s + "\n";
}

std::string probe_png(const std::vector<ProbeRow>& rows) {
  const auto targets = distinct(rows, [](const ProbeRow& r) { return r.target; });
  const auto bars = distinct(rows, [](const ProbeRow& r) { return r.source + " " + r.readout; });
  const int bw = 9, gap = 18, left = 50, right = 20, top = 30 + 16 * int((bars.size() + 3) / 4), bottom = 40, ph = 300;
  const int W = std::max(left + int(targets.size()) * (int(bars.size()) * bw + gap) + right, 560), H = top + ph + bottom;
  const int gw = (W - left - right) / int(targets.size());  // a group per target, its bars centred in it
  const int pad = (gw - int(bars.size()) * bw) / 2;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  const double lo = -0.5, hi = 1.0;  // R² below −0.5 is drawn at −0.5 (the CSV has the value)
  auto y_of = [&](double v) { return top + int((hi - std::clamp(v, lo, hi)) / (hi - lo) * ph); };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  for (double v : {-0.5, 0.0, 0.5, 1.0}) {
    cv::line(img, {left, y_of(v)}, {W - right, y_of(v)}, v == 0 ? cv::Scalar(0, 0, 0) : cv::Scalar(210, 210, 210), 1);
    cv::putText(img, fmt::format("{:.1f}", v), {8, y_of(v) + 4}, font, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  // features grey, pred_k blue and copy_k orange (darker with k), the MLP bar a lighter shade of its source's
  auto colour = [&](const std::string& bar) {
    const std::string src = bar.substr(0, bar.find(' '));
    const bool mlp = bar.ends_with("mlp");
    const int k = src.find("_k") == std::string::npos ? 0 : std::stoi(src.substr(src.find("_k") + 2));
    cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(0, 0, mlp ? 150 : 60)), bgr;
    if (k > 0) hsv = cv::Scalar(src.starts_with("pred") ? 110 : 15, mlp ? 110 : 230, 255 - 22 * k);
    cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
    const cv::Vec3b c = bgr.at<cv::Vec3b>(0, 0);
    return cv::Scalar(c[0], c[1], c[2]);
  };
  for (const ProbeRow& r : rows) {
    const int ti = int(std::find(targets.begin(), targets.end(), r.target) - targets.begin());
    const int bi = int(std::find(bars.begin(), bars.end(), r.source + " " + r.readout) - bars.begin());
    const int x0 = left + ti * gw + pad + bi * bw;
    const double v = std::isfinite(r.score.r2) ? r.score.r2 : 0;
    cv::rectangle(img, cv::Point(x0, std::min(y_of(0), y_of(v))), cv::Point(x0 + bw - 2, std::max(y_of(0), y_of(v))),
                  colour(r.source + " " + r.readout), cv::FILLED);
  }
  for (std::size_t t = 0; t < targets.size(); ++t) {
    const int tw = cv::getTextSize(targets[t], font, 0.4, 1, nullptr).width;
    cv::putText(img, targets[t], {left + int(t) * gw + (gw - tw) / 2, top + ph + 16}, font, 0.4, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
  }
  for (std::size_t b = 0; b < bars.size(); ++b) {
    const int x = 10 + int(b % 4) * 140, y = 10 + int(b / 4) * 16;
    cv::rectangle(img, cv::Point(x, y), cv::Point(x + 10, y + 10), colour(bars[b]), cv::FILLED);
    cv::putText(img, bars[b], {x + 14, y + 10}, font, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  cv::putText(img, "R2 per target, held-out episodes (bars cut at -0.5)", {left, H - 8},
              font, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  std::vector<uchar> buf;
  JWM_CHECK(cv::imencode(".png", img, buf), "probe: PNG encoding failed");
  return std::string(buf.begin(), buf.end());
}

}  // namespace jwm
