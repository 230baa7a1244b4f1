//! The one way `handover-core` spreads work over threads: contiguous chunks
//! of a slice, each on a scoped thread (the calling thread takes the first),
//! results in the chunks' order, a panic on any thread re-raised on the
//! caller. Used where results must not depend on the thread count: RCV's
//! normal estimation and K-Means restarts, and the ONNX sessions of a batch.

/// `work(chunk_index, chunk)` over up to `threads` contiguous chunks of
/// `items` (`threads` is clamped to 1..=items.len()); the results are in
/// chunk order. One thread, or one item, runs on the caller alone.
pub fn map_chunks<T: Sync, R: Send>(items: &[T], threads: usize, work: impl Fn(usize, &[T]) -> R + Sync) -> Vec<R> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return vec![work(0, items)];
    }
    let chunk = items.len().div_ceil(threads);
    let work = &work;
    std::thread::scope(|scope| {
        let mut chunks = items.chunks(chunk).enumerate();
        let first = chunks.next();
        let others: Vec<_> = chunks.map(|(k, part)| scope.spawn(move || work(k, part))).collect();
        let mut results: Vec<R> = first.map(|(k, part)| work(k, part)).into_iter().collect();
        results.extend(others.into_iter().map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))));
        results
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_every_item_once_in_order_on_any_thread_count() {
        let items: Vec<u32> = (0..10).collect();
        for threads in [0, 1, 2, 3, 4, 10, 64] {
            let parts = map_chunks(&items, threads, |k, part| (k, part.to_vec()));
            let indices: Vec<usize> = parts.iter().map(|(k, _)| *k).collect();
            assert_eq!(indices, (0..parts.len()).collect::<Vec<_>>(), "{threads} threads");
            assert_eq!(parts.into_iter().flat_map(|(_, p)| p).collect::<Vec<_>>(), items, "{threads} threads");
        }
        assert_eq!(map_chunks(&items, 3, |_, part| part.len()), vec![4, 4, 2]);
        let empty: [u32; 0] = [];
        assert_eq!(map_chunks(&empty, 4, |_, part| part.len()), vec![0]);
    }
}
