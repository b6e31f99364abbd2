"""What a run leaves: results files and figures, the animation, the HTML report and the tables in docs/."""
