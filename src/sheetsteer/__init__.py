"""sheetsteer: paper-sheet control by steerable nips (hybrid automata)."""
