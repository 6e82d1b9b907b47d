"""deckmark.markers"""
