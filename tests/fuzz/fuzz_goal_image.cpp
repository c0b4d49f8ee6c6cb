// Fuzz target: goal images from files ("Goal image from file…": any image a user picks).
#include "fuzz_target.h"
#include "curriculum/custom_goals.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = teesim::fuzz::writeInput(data, size, "goal.png");
    teesim::fuzz::expectAcceptOrRefuse(path, [&] {
        const cv::Mat img = teesim::curriculum::readGoalImage(path);
        (void)teesim::curriculum::goalObservation(img, 64);
    });
    return 0;
}
