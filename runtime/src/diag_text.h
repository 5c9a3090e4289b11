// Shared by the load-time checks, which build their one-line messages with std::string
// concatenation. GCC 12 at -O3 reports a false -Wrestrict inside libstdc++ for
// `"literal" + std::string&&` (GCC bug 105329); silence exactly that warning in these files.
#pragma once
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ == 12
#pragma GCC diagnostic ignored "-Wrestrict"
#endif
