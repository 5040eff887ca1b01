"""Recording: offscreen MuJoCo renders of the humanoid written as MP4 videos."""
