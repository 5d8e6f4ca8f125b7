# rt/ links only the C++ library, Eigen and the bank format. Nothing here may depend on offline/, CHOLMOD, LCM or glib.

# The bank format: the one library both offline/ (writer) and rt/ (reader) use.
add_library(tensorhap_bank
  bank/src/bank.cc
  bank/src/writer.cc
  bank/src/crc32c.cc)
add_library(tensorhap::bank ALIAS tensorhap_bank)
set_target_properties(tensorhap_bank PROPERTIES EXPORT_NAME bank OUTPUT_NAME tensorhap_bank)
target_include_directories(tensorhap_bank PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/bank/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(tensorhap_bank PRIVATE $<BUILD_INTERFACE:tensorhap_warnings>)

install(TARGETS tensorhap_bank EXPORT tensorhapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY bank/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
