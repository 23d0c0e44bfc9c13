//! Per-core utilization of a running board, read from the chip's own tables (not from the
//! compiler's bookkeeping), for the chip-backed agents' summaries and the per-core figure.

use chip::{Board, CoreAddress, CoreLimits, CoreSlot};
use compiler::BlockUtilization;

/// One entry per core in use, as fractions of `limits`, labelled by `label(slot, address)`.
pub fn board_core_utilization(
    board: &Board,
    limits: &CoreLimits,
    label: impl Fn(CoreSlot, CoreAddress) -> String,
) -> Vec<BlockUtilization> {
    (0..board.n_cores())
        .filter_map(|i| {
            let slot = CoreSlot(i as u32);
            let usage = board.core_usage(slot)?;
            let address = board.address(slot)?;
            Some(BlockUtilization {
                label: label(slot, address),
                compartments: (usage.compartments, u64::from(limits.max_compartments)),
                in_axons: (usage.input_axons, u64::from(limits.max_input_axons)),
                out_axons: (usage.output_axons, u64::from(limits.max_output_axons)),
                synapse_bits: (usage.synapse_bits, limits.max_synapse_bits),
            })
        })
        .collect()
}
