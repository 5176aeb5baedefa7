file(GLOB_RECURSE ENVGRID_COMMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(envgrid_common STATIC ${ENVGRID_COMMON_SOURCES})
target_include_directories(envgrid_common PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(envgrid_common PUBLIC embree TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json
  PkgConfig::OIIO OpenSSL::Crypto CURL::libcurl Threads::Threads)
# stb_image (Debian's libstb, the decoder tinygltf uses): its header read checks an image's size before decoding.
find_library(ENVGRID_STB_LIBRARY stb REQUIRED)
target_link_libraries(envgrid_common PUBLIC ${ENVGRID_STB_LIBRARY})
