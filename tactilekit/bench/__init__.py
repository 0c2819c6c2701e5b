"""The paper's experiment in batch: trials, a resumable results store, reports."""
