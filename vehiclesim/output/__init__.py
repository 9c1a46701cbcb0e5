"""What a run leaves behind: the Rerun recording, summary.json and the PNG report."""
