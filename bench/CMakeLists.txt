find_package(benchmark 1.7 REQUIRED CONFIG)
add_executable(hfvc_bench bench_hfvc.cpp)
target_link_libraries(hfvc_bench PRIVATE hfvc_sim benchmark::benchmark)
target_compile_definitions(hfvc_bench PRIVATE HFVC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
