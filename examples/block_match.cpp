// Example 4 — block-match two camera images (core + opencv).
//
// Without an H.264 encoder, egoflow's block matcher computes the field from grey images: one
// vector per 16×16 block, each with a status (flat texture and repetitive patterns are reported,
// never matched to noise). The field then goes to fit_field_se2 like an encoder's. Here two
// images of a random texture, the second shifted by (5.25, −3.5) px. Usage: block_match [A.png B.png]
#include <cstdio>
#include <egoflow/egoflow.hpp>
#include <egoflow/opencv/block_matcher.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

int main(int argc, char** argv) {
  cv::Mat prev, curr;
  if (argc == 3) {
    prev = cv::imread(argv[1], cv::IMREAD_GRAYSCALE), curr = cv::imread(argv[2], cv::IMREAD_GRAYSCALE);
    if (prev.empty() || curr.empty()) return std::fprintf(stderr, "cannot read %s or %s\n", argv[1], argv[2]), 1;
  } else {
    cv::Mat texture(600, 760, CV_8UC1);
    cv::randu(texture, 0, 255);
    cv::GaussianBlur(texture, texture, cv::Size(0, 0), 2.0);  // a ground-like texture, not pixel noise
    prev = texture(cv::Rect(60, 60, 640, 480)).clone();
    // curr(x) = prev(x + d): a point of curr was at x + d in prev.
    const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, 5.25, 0, 1, -3.5);
    cv::warpAffine(texture, curr, shift, texture.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP);
    curr = curr(cv::Rect(60, 60, 640, 480)).clone();
  }
  egoflow::opencv::BlockMatcher matcher;  // defaults: 16-px blocks, ±64 px reach
  if (matcher.configure(prev.cols, prev.rows) != egoflow::Status::ok) return std::fprintf(stderr, "image too small\n"), 1;
  std::vector<egoflow::MotionVector<float>> field(matcher.blocks());
  std::vector<egoflow::opencv::BlockStatus> status(field.size());
  const egoflow::Status s = matcher.match(egoflow::opencv::view(prev), egoflow::opencv::view(curr), {field.data(), field.size()},
                                          {status.data(), status.size()});
  if (s != egoflow::Status::ok) return std::fprintf(stderr, "match: %s\n", egoflow::to_string(s)), 1;
  std::printf("%zu blocks: %zu matched, %zu flat, %zu ambiguous; image noise %.2f grey levels\n", field.size(),
              matcher.stats().ok, matcher.stats().flat, matcher.stats().ambiguous, matcher.stats().noise_sigma);

  egoflow::FieldFitWorkspace<float> ws(field.size());
  const auto fit = egoflow::fit_field_se2(egoflow::MotionFieldView<float>(field.data(), field.size(), 0.0), {}, ws);
  if (!fit.ok()) return std::fprintf(stderr, "fit: %s\n", egoflow::to_string(fit.status)), 1;
  std::printf("prev_T_curr: translation (%.3f, %.3f) px, rotation %.4f rad, %zu inliers\n", fit.model.translation().x(),
              fit.model.translation().y(), fit.model.angle(), fit.num_inliers);
  const bool right = std::abs(fit.model.translation().x() - 5.25f) < 0.1f && std::abs(fit.model.translation().y() + 3.5f) < 0.1f;
  return argc == 3 || right ? 0 : 1;
}
