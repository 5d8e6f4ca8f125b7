// The tensor bank file layout: plain data, fixed-width fields, little-endian, shared by writer and reader
// like a wire-protocol header. docs/bank.md describes it for people; this file is the definition.
//
// File = Header (1024 bytes) | sections, each starting on a 64-byte boundary, in any order, none overlapping.
// The checksum is CRC-32C over the whole file with Header::checksum read as zero.
#pragma once

#include <cstddef>
#include <cstdint>
#include <type_traits>

namespace tensorhap::bank {

inline constexpr char kMagic[8] = {'T', 'N', 'S', 'R', 'B', 'A', 'N', 'K'};
inline constexpr std::uint16_t kVersionMajor = 1;  ///< a reader refuses any other major version
inline constexpr std::uint16_t kVersionMinor = 0;  ///< a reader accepts any minor version (added sections only)
inline constexpr std::uint32_t kEndianMarker = 0x01020304u;  ///< written natively; reads back as 0x04030201 if swapped
inline constexpr std::size_t kAlignment = 64;
inline constexpr std::size_t kMaxSections = 16;

enum class Precision : std::uint32_t { kFloat64 = 1, kFloat32 = 2 };

/// Section identifiers. Unknown ids are skipped by readers (so a minor version can add sections).
enum class SectionId : std::uint32_t {
  kNone = 0,
  kNodes = 1,        ///< StoredNode[num_stored]
  kTriangles = 2,    ///< Triangle[num_triangles]: the surface, in stored-node indices
  kCandidates = 3,   ///< Candidate[num_candidates]
  kBlockNode = 4,    ///< uint32[num_blocks]: stored-node index k of each kept block
  kBlocks = 5,       ///< (float|double)[9 * num_blocks]: C_kn, row-major, m/N
  kProvenance = 6,   ///< UTF-8 JSON text, not NUL-terminated: hashes, parameters, build time, tool version
};

struct SectionEntry {
  std::uint32_t id;         ///< SectionId
  std::uint32_t elem_size;  ///< bytes per element
  std::uint64_t offset;     ///< from the start of the file; multiple of kAlignment
  std::uint64_t count;      ///< number of elements
  std::uint64_t bytes;      ///< == elem_size * count
};
static_assert(sizeof(SectionEntry) == 32);

/// Flags of a stored node.
enum NodeFlags : std::uint32_t {
  kNodeSurface = 1u << 0,    ///< on the boundary surface
  kNodeCandidate = 1u << 1,  ///< a contact candidate (has a Candidate entry)
  kNodeFixed = 1u << 2,      ///< a fixed (Dirichlet) node: never moves, has no blocks
  kNodeSpring = 1u << 3,     ///< carries an infinite-length spring
};

struct StoredNode {
  std::uint32_t mesh_index;  ///< 0-based position in the mesh file's node list
  std::uint32_t flags;       ///< NodeFlags
  std::int64_t file_id;      ///< the mesh file's own id, for display
  double position[3];        ///< rest position, m
  double normal[3];          ///< unit outward vertex normal (zero for interior nodes)
  std::int32_t candidate;    ///< index into Candidates, or -1
  std::uint32_t reserved;
};
static_assert(sizeof(StoredNode) == 72);

struct Triangle {
  std::uint32_t v[3];  ///< stored-node indices, wound so (v1-v0)x(v2-v0) points out of the body
  std::int32_t tag;    ///< boundary tag from the mesh file, 0 when none
};
static_assert(sizeof(Triangle) == 16);

/// One contact candidate n. Its kept blocks are block_node/blocks[first_block, first_block + num_blocks),
/// sorted by stored-node index; the self block C_nn is always among them and is also stored here in float64.
struct Candidate {
  std::uint32_t stored_index;  ///< this candidate's stored-node index
  std::uint32_t num_blocks;
  std::uint64_t first_block;
  double c_nn[9];  ///< C_nn, row-major, m/N (float64 whatever the bank precision)
  double f_n[9];   ///< F_n = C_nn^-1, row-major, N/m
  double c_nn_norm;  ///< spectral norm of C_nn, m/N: the pruning reference
  double reserved;
};
static_assert(sizeof(Candidate) == 168);

struct Header {
  char magic[8];                 ///< kMagic
  std::uint16_t version_major;   ///< kVersionMajor
  std::uint16_t version_minor;   ///< kVersionMinor
  std::uint32_t endian_marker;   ///< kEndianMarker
  std::uint32_t header_bytes;    ///< sizeof(Header)
  std::uint32_t precision;       ///< Precision of kBlocks
  std::uint64_t file_bytes;      ///< total file size
  std::uint64_t num_mesh_nodes;  ///< nodes in the source mesh
  std::uint64_t num_mesh_tets;   ///< tets in the source mesh
  std::uint64_t num_stored;      ///< StoredNode entries
  std::uint64_t num_triangles;   ///< Triangle entries
  std::uint64_t num_candidates;  ///< Candidate entries
  std::uint64_t num_blocks;      ///< kept blocks
  std::uint64_t num_blocks_unpruned;  ///< blocks before pruning (num_candidates * number of non-fixed stored nodes)
  double threshold;              ///< pruning threshold (relative to ||C_nn||)
  double length_scale_m;         ///< bounding-box diagonal of the mesh, m (for tolerances)
  std::uint32_t num_sections;    ///< used entries of sections
  std::uint32_t checksum;        ///< CRC-32C of the file with this field read as zero
  SectionEntry sections[kMaxSections];
  std::uint8_t reserved[1024 - 112 - 32 * kMaxSections];
};
static_assert(sizeof(Header) == 1024);
static_assert(std::is_trivially_copyable_v<Header> && std::is_standard_layout_v<Header>);
static_assert(offsetof(Header, sections) == 112);

}  // namespace tensorhap::bank
